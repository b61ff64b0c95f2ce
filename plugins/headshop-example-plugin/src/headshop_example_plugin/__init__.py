"""An example Head Shop plugin: the XYZF plain-text mesh format (see README.md)."""

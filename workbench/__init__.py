"""Head Shop: animated head models with anatomical structure (Kähler et al. 2002)."""
from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _version

try:
    __version__ = _version("headshop")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.1.0"

SOFTWARE_NAME = "Head Shop"

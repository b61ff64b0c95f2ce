"""Sub-commands of `headshop`: each module defines register(subparsers)."""

"""Project exceptions: each message says what is wrong, where, and what to do."""


class HeadShopError(Exception):
    """Base of every error a user can act on."""


class InputError(HeadShopError, ValueError):
    """Bad input data: a file, an array, a parameter."""


class MeshReadError(InputError):
    """A mesh file that cannot be read."""


class LandmarkError(InputError):
    """Landmark data that is missing, unknown or inconsistent."""


class WarpError(InputError):
    """A warp that cannot be fitted to the given landmarks."""


class HeadFileError(InputError):
    """A head or case file that is damaged, foreign or from a newer version."""


class NormTableError(InputError):
    """A norm table that does not parse or is inconsistent."""


class Cancelled(HeadShopError):
    """A long operation stopped because the user cancelled it."""

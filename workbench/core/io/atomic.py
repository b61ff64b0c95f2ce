"""Write files so that a failure never leaves a half-written file: temporary file, flush, fsync, rename."""
from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from workbench.core.errors import InputError


@contextlib.contextmanager
def atomic_path(path, suffix: str | None = None):
    """Yield a temporary path beside ``path``; on success it replaces ``path``, on error it is removed."""
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.exists():
        raise InputError(f"cannot write {path}: folder {parent} does not exist; create it or choose another path.")
    if not os.access(parent, os.W_OK):
        raise InputError(f"cannot write {path}: folder {parent} is not writable; choose another output path.")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix or path.suffix or ".tmp", dir=parent)
    os.close(fd)
    try:
        yield Path(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        # mkstemp makes 0600 files; give the result the old file's mode, or the usual 0644.
        os.chmod(tmp, path.stat().st_mode & 0o777 if path.exists() else 0o644)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_open(path, mode: str = "wb", **kwargs):
    """Open a temporary file for writing that becomes ``path`` only when the block succeeds."""
    with atomic_path(path) as tmp:
        with open(tmp, mode, **kwargs) as fh:
            yield fh


def check_outputs(wanted) -> None:
    """Refuse bad output paths before any work, so a failed run writes nothing.

    ``wanted``: (flag, path or None, allowed suffixes or None) per output; checks suffix, that no path is
    given twice, and that each folder exists and is writable.
    """
    seen: dict = {}
    for flag, value, suffixes in wanted:
        if not value:
            continue
        path = Path(value)
        if suffixes and path.suffix.lower() not in suffixes:
            raise InputError(f"{flag} {value}: use a file name ending in {' or '.join(suffixes)}.")
        key = path.resolve()
        if key in seen:
            raise InputError(f"{flag} {value}: the same file is given to {seen[key]}; each output needs its own "
                             "file.")
        seen[key] = flag
        parent = path.parent if str(path.parent) else Path(".")
        if not parent.is_dir():
            raise InputError(f"{flag} {value}: folder {parent} does not exist; create it or choose another path.")
        if not os.access(parent, os.W_OK):
            raise InputError(f"{flag} {value}: folder {parent} is not writable; choose another output path.")

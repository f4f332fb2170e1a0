"""Files in and out: inputs checked once, outputs written so that a failure
leaves nothing half-written behind."""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

__all__ = ["atomic_path", "existing_file"]


def existing_file(path) -> Path:
    """``path`` as a Path, or one ``InputError`` line when it is not a file."""
    from ..errors import InputError

    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    if not path.is_file():
        raise InputError(f"{path}: not a file")
    return path


@contextmanager
def atomic_path(path):
    """Yield a temporary path next to ``path``; on success it replaces ``path``.

    On any exception the temporary file is removed and ``path`` is untouched.
    The temporary lives in the same folder so that ``os.replace`` is a rename.

    Examples
    --------
    >>> with atomic_path(tmp_path / "grid.npz") as tmp:   # doctest: +SKIP
    ...     with open(tmp, "wb") as f:
    ...         np.savez(f, labels=labels)
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    # mkstemp makes the file private (0600); an output gets the usual mode
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise

"""Files in and out: inputs checked once, outputs all-or-nothing.

A file is written beside its target and renamed over it (:func:`atomic_path`);
a folder of outputs is built in a hidden sibling and renamed into place at the
end (:func:`atomic_folder`), so that a failure, a Ctrl-C or a ``kill -9`` at
any moment leaves either the complete previous state or the complete new one.
A rename within one folder is atomic on POSIX file systems; replacing a folder
that exists uses Linux's ``renameat2(RENAME_EXCHANGE)``, which swaps the two
names in one step (elsewhere two renames, with a moment in between where the
target name is missing).
"""

from __future__ import annotations

import ctypes
import errno
import hashlib
import os
import shutil
import socket
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

from ..errors import InputError, OutputConflict

__all__ = ["atomic_path", "atomic_folder", "check_output_file", "check_output_folder", "existing_file", "OutputConflict"]

# ENAMETOOLONG comes from the first system call that meets the long name; we
# check up front, so that a fit is not run only to fail when writing
_DEFAULT_NAME_MAX = 255
_STAGING = ".autorig-tmp-"
_RENAME_EXCHANGE = 2  # linux/fs.h


def _as_path(path, what: str) -> Path:
    if isinstance(path, bytes):
        path = os.fsdecode(path)
    if not isinstance(path, (str, os.PathLike)):
        raise InputError(f"{what} must be a file path (str or os.PathLike), got {type(path).__name__}")
    if not os.fspath(path):
        raise InputError(f"{what} is empty; expected a file path")
    path = Path(path)
    return path


def _name_max(folder: Path) -> int:
    try:
        return os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError, AttributeError):
        return _DEFAULT_NAME_MAX


def _check_name_lengths(path: Path) -> None:
    """One line naming the path component that is longer than the file system allows."""
    anchor = _nearest_existing(path)
    limit = _name_max(anchor if os.path.isdir(anchor) else anchor.parent)
    for part in path.parts:
        if len(os.fsencode(part)) > limit:
            raise InputError(
                f"a name in the path is {len(os.fsencode(part))} bytes long ({part[:32]}...); "
                f"the file system allows at most {limit} bytes per name"
            )


def _nearest_existing(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists (symbolic links followed)."""
    path = Path(os.path.abspath(path))
    while not os.path.exists(path) and path != path.parent:
        path = path.parent
    return path


def existing_file(path) -> Path:
    """``path`` as a Path, or one ``InputError`` line when it is not a readable file.

    Raises
    ------
    InputError
        ``path`` is not a str/PathLike, is missing, is a folder, is a loop
        of symbolic links, has a name longer than the file system allows, or
        cannot be read.
    """
    path = _as_path(path, "the input")
    _check_name_lengths(path)
    try:
        os.stat(path)
    except FileNotFoundError:
        if os.path.islink(path):
            raise InputError(f"{path}: a symbolic link to {os.readlink(path)}, which does not exist") from None
        raise InputError(f"{path}: no such file") from None
    except OSError as exc:
        # ELOOP (a loop of links), EACCES on a parent folder, ENOTDIR ...
        raise InputError(f"{path}: cannot open: {exc.strerror}") from None
    if not path.is_file():
        raise InputError(f"{path}: not a file" + (" (a folder)" if path.is_dir() else ""))
    if not os.access(path, os.R_OK):
        raise InputError(f"{path}: no permission to read it")
    return path


@contextmanager
def atomic_path(path):
    """Yield a temporary path next to ``path``; on success it replaces ``path``.

    On any exception (KeyboardInterrupt included) the temporary file is
    removed and ``path`` is untouched. The temporary lives in the same folder
    so that ``os.replace`` is a rename.

    Raises
    ------
    InputError
        ``path`` is a folder, its folder does not exist or cannot be
        written, or a name in it is too long.

    Examples
    --------
    >>> with atomic_path(tmp_path / "grid.npz") as tmp:   # doctest: +SKIP
    ...     with open(tmp, "wb") as f:
    ...         np.savez(f, labels=labels)
    """
    path = check_output_file(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name[:64]}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise InputError(f"{path}: cannot write in {path.parent}: {exc.strerror}") from None
    os.close(fd)
    # mkstemp makes the file private (0600); an output gets the usual mode
    os.chmod(tmp, 0o666 & ~_umask())
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def check_output_file(path) -> Path:
    """Check that ``path`` can be written as a file, before any work is done.

    Raises
    ------
    InputError
        ``path`` is a folder, its folder does not exist or cannot be
        written, or a name in it is too long.
    """
    path = _as_path(path, "the output")
    _check_name_lengths(path)
    if path.is_dir():
        raise InputError(f"{path}: is a folder; expected the path of a file to write")
    if not path.parent.is_dir():
        raise InputError(f"{path}: the folder {path.parent} does not exist")
    if not os.access(path.parent, os.W_OK | os.X_OK):
        raise InputError(f"{path}: no permission to write in {path.parent}")
    return path


def _umask() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return umask


def check_output_folder(out, *, force: bool = False) -> Path:
    """Check that ``out`` can become a folder of outputs, before any work is done.

    Parameters
    ----------
    out : str or PathLike
        The folder to write. Missing parent folders are allowed (they are made).
    force : bool
        Allow ``out`` to exist already (it is then replaced whole).

    Returns
    -------
    Path
        ``out``, with a symbolic link to a folder followed.

    Raises
    ------
    InputError
        A name longer than the file system allows; a parent that is a file
        or a dangling symbolic link; ``out`` a file, a dangling link, or a
        folder with files in it and ``force`` false; no permission to write
        in the nearest existing parent.
    """
    out = _as_path(out, "the output folder")
    out = Path(os.path.abspath(out))
    _check_name_lengths(out)
    # walk down from the root: the first part that is not a folder is the culprit
    for part in [*reversed(out.parents)][1:] + [out]:
        if os.path.islink(part) and not part.exists():
            raise InputError(f"{out}: {part} is a symbolic link to {os.readlink(part)}, which does not exist")
        if not part.exists():
            break
        if not part.is_dir():
            if part == out:
                raise InputError(f"{out}: is a file; the output must be a folder")
            raise InputError(f"{out}: {part} is a file, so no folder can be made in it")
    if out.is_dir():
        out = out.resolve()
        if not force and any(out.iterdir()):
            raise InputError(f"{out}: the output folder exists; --force (force=True) replaces it whole")
    anchor = _nearest_existing(out.parent)
    if not os.access(anchor, os.W_OK | os.X_OK):
        raise InputError(f"{out}: no permission to write in {anchor}")
    return out


def _identity(path: Path):
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return None
    return (st.st_dev, st.st_ino)


def _staging_prefix(out: Path) -> str:
    # the host is part of the name so that only this host's dead runs are cleaned up
    host = hashlib.sha1(socket.gethostname().encode()).hexdigest()[:6]
    return f".{out.name[:64]}{_STAGING}{host}-"


def remove_stale(out: Path) -> None:
    """Remove the staging folders that killed runs (SIGKILL, power loss) left beside ``out``."""
    prefix = _staging_prefix(out)
    try:
        entries = list(out.parent.iterdir())
    except OSError:
        return
    for entry in entries:
        if not entry.name.startswith(prefix):
            continue
        try:
            pid = int(entry.name[len(prefix):].split("-")[0])
            os.kill(pid, 0)
        except ProcessLookupError:
            shutil.rmtree(entry, ignore_errors=True)
        except (ValueError, PermissionError, OSError):
            pass  # alive (or not ours to judge)


def _fsync_tree(folder: Path) -> None:
    """Flush the staged files and folders to disk, so that the rename never
    exposes a folder whose files are still empty after a crash."""
    for root, dirs, files in os.walk(folder):
        for name in files:
            fd = os.open(os.path.join(root, name), os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        _fsync_dir(Path(root))


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems do not sync folders
    finally:
        os.close(fd)


def _exchange(a: Path, b: Path) -> bool:
    """Swap the names ``a`` and ``b`` atomically; False where the system cannot."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd = -100
    rc = renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), _RENAME_EXCHANGE)
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
        return False  # a file system without exchange
    raise OSError(err, os.strerror(err), str(b))


class _FolderLock:
    """An exclusive lock on a folder held only while a run commits its
    outputs: commits into one folder take turns, so that "is the target
    still as this run found it" and the rename are one step."""

    def __init__(self, folder: Path):
        self.folder, self.fd = folder, None

    def __enter__(self):
        try:
            import fcntl
        except ImportError:  # Windows: no advisory locks; the renames still are atomic
            return self
        self.fd = os.open(self.folder, os.O_RDONLY)
        fcntl.flock(self.fd, fcntl.LOCK_EX)
        return self

    def __exit__(self, *exc):
        if self.fd is not None:
            os.close(self.fd)  # closing releases the lock


@contextmanager
def atomic_folder(out, *, force: bool = False, clean_stale: bool = True):
    """Build a folder of outputs in a hidden sibling; rename it to ``out`` at the end.

    Whatever happens inside the ``with`` block (an error, Ctrl-C, SIGKILL),
    ``out`` is either as it was or the complete new folder: with ``force``
    an existing ``out`` is replaced whole (no file of the old one is left),
    without it an ``out`` with files in it is refused before anything is
    done. Two runs on one ``out`` at the same time: the first to finish wins,
    the other raises :func:`OutputConflict` and leaves nothing.

    Parameters
    ----------
    out : str or PathLike
        The folder to write; missing parents are made (and removed again if
        the block fails).
    force : bool
        Replace an existing ``out``.
    clean_stale : bool
        First remove the staging folders that killed runs left beside
        ``out`` (:func:`remove_stale`). That lists ``out``'s parent folder, so
        a batch writing thousands of folders into one parent passes False
        and cleans once itself (at start and after a killed worker).

    Yields
    ------
    Path
        The staging folder to write the outputs into.

    Raises
    ------
    InputError
        From :func:`check_output_folder`; OutputConflict (an InputError)
        when another run wrote ``out`` while this one ran.

    Examples
    --------
    >>> with atomic_folder(tmp_path / "fit", force=True) as tmp:   # doctest: +SKIP
    ...     (tmp / "rig.json").write_text(text)
    """
    out = check_output_folder(out, force=force)
    made = []
    for parent in reversed(out.parents):
        if not parent.exists():
            try:
                parent.mkdir()
            except OSError as exc:
                _remove_made(made)
                raise InputError(f"{out}: cannot make the folder {parent}: {exc.strerror}") from None
            made.append(parent)
    before = _identity(out)
    if clean_stale:
        remove_stale(out)
    staging = out.parent / f"{_staging_prefix(out)}{os.getpid()}-{os.urandom(3).hex()}"
    try:
        staging.mkdir()
        yield staging
        _fsync_tree(staging)
        _commit(staging, out, before)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        _remove_made(made)
        raise


def _commit(staging: Path, out: Path, before) -> None:
    with _FolderLock(out.parent):
        if _identity(out) != before:
            raise OutputConflict(f"{out}: another run wrote this folder while this one ran; this run wrote nothing")
        if before is None:
            os.rename(staging, out)
        elif _exchange(staging, out):
            shutil.rmtree(staging, ignore_errors=True)  # the old folder, now under the staging name
        else:
            old = staging.with_name(staging.name + "-old")
            os.rename(out, old)
            os.rename(staging, out)
            shutil.rmtree(old, ignore_errors=True)
        _fsync_dir(out.parent)


def _remove_made(made: list) -> None:
    for folder in reversed(made):
        try:
            folder.rmdir()
        except OSError:
            break

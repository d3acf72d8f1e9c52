"""Atomic file writing: write-then-rename, so a reader never sees half a file and a
failed write leaves the previous file intact. Any module that writes a result file
uses these (scans' sidecars, maps, metrics, reports)."""

import os
from pathlib import Path
import tempfile

from .errors import GwmapError

__all__ = ["atomic_write_bytes", "atomic_write_text"]


def _read_umask():
    # os.umask can only be read by setting it; done once at import, before any thread
    # of ours could be creating files.
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _read_umask()


def atomic_write_bytes(path, data):
    """Write ``data`` to ``path`` so that it is either fully replaced or untouched.

    The bytes go to a temporary file in the same directory (same file system, so the
    final rename is atomic), are flushed and fsync'ed, and the temporary file is then
    renamed over ``path`` with :func:`os.replace`. On any failure the temporary file
    is removed and an existing ``path`` keeps its previous content. The new file gets
    the permissions of the file it replaces, or the usual ``0o666 & ~umask``.

    Parameters
    ----------
    path : str or os.PathLike
        Destination file; its directory must exist.
    data : bytes-like
        Content.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    GwmapError
        When the file cannot be written (missing or read-only directory, full disk);
        the message names the path and the reason.
    """
    path = Path(path)
    directory = path.parent
    try:
        mode = path.stat().st_mode & 0o7777
    except OSError:
        mode = 0o666 & ~_UMASK
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    except OSError as exc:
        raise GwmapError(f"cannot write {path}: {exc.strerror or exc}") from exc
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        # mkstemp creates the file 0o600; a map others read should not be private.
        os.chmod(tmp_name, mode)
        os.replace(tmp_name, path)
    except BaseException as exc:
        try:
            os.unlink(tmp_name)
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise GwmapError(f"cannot write {path}: {exc.strerror or exc}") from exc
        raise
    _fsync_directory(directory)
    return path


def _fsync_directory(directory):
    # Makes the rename itself durable on POSIX; directories cannot be opened (or need
    # not be synced) on some platforms, where this is skipped.
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write_text(path, text, encoding="utf-8"):
    """Write ``text`` to ``path`` atomically (see :func:`atomic_write_bytes`).

    Parameters
    ----------
    path : str or os.PathLike
    text : str
        Written as given: no newline translation on any platform.
    encoding : str

    Returns
    -------
    pathlib.Path
    """
    return atomic_write_bytes(path, text.encode(encoding))


# ------------------------------------------------------------------------------ nav2

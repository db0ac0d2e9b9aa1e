"""Atomic file output: write to a temporary file in the same folder, fsync, then rename.

A reader (or a run killed with ``kill -9``) sees either the old file or the new one, never half.
Every file and folder jaxuw writes goes through this module (:func:`atomic_write_bytes`,
:func:`make_dirs`, :class:`RunLock`), so a command can list what it created (:func:`journal`) and
take it back when a write fails (:func:`undo`): a full disk leaves no half-written output.
"""

from __future__ import annotations

import contextlib
import errno
import io
import json
import os
import tempfile
from collections.abc import Iterator

import numpy as np

#: the errors of a write that the user must fix outside jaxuw (free space, quota, a read-only or
#: forbidden folder): one line naming the path, exit 2
WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM})


def is_write_error(exc: BaseException) -> bool:
    """Whether ``exc`` is an OSError of :data:`WRITE_ERRNOS`."""
    return isinstance(exc, OSError) and exc.errno in WRITE_ERRNOS


class Written:
    """The files and folders created (not merely replaced) while a :func:`journal` was open, in order."""

    def __init__(self) -> None:
        self.paths: list[tuple[str, bool]] = []  # (absolute path, is a folder)


_JOURNALS: list[Written] = []


@contextlib.contextmanager
def journal() -> Iterator[Written]:
    """Record every file and folder this module creates inside the ``with`` block."""
    w = Written()
    _JOURNALS.append(w)
    try:
        yield w
    finally:
        _JOURNALS.remove(w)


def _created(path: str, folder: bool) -> None:
    for w in _JOURNALS:
        w.paths.append((os.path.abspath(path), folder))


def undo(written: Written, keep=lambda folder: False) -> list[str]:
    """Delete what ``written`` lists, newest first (a folder only when empty), except the files of
    folders for which ``keep(folder)`` is true (a run directory that a resume continues); returns
    those folders."""
    kept: list[str] = []
    for path, folder in reversed(written.paths):
        try:
            if folder:
                if not os.listdir(path):
                    os.rmdir(path)
            elif keep(os.path.dirname(path)):
                kept += [] if os.path.dirname(path) in kept else [os.path.dirname(path)]
            elif os.path.lexists(path):
                os.unlink(path)
        except OSError:
            pass
    return kept


def _mkdir(path: str, mode: int) -> None:
    os.mkdir(path, mode)


def make_dirs(path: str, mode: int = 0o777) -> None:
    """``os.makedirs(path, exist_ok=True)``, each folder it creates recorded in the open journals."""
    path = os.path.abspath(path)
    if os.path.isdir(path):
        return
    parent = os.path.dirname(path)
    if parent != path:
        make_dirs(parent, mode)
    try:
        _mkdir(path, mode)
    except FileExistsError:
        if not os.path.isdir(path):
            raise
        return
    _created(path, True)


def _write(fh, data: bytes, path: str) -> None:
    """Write ``data`` to ``fh``, the open file ``path``, and put it on disk (every byte jaxuw writes)."""
    fh.write(data)
    fh.flush()
    os.fsync(fh.fileno())


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str, data: bytes, mode: int | None = None, journaled: bool = True) -> None:
    """Write ``data`` to ``path`` atomically, with file mode ``mode`` (default: 0666 less the umask);
    a new file goes into the open journals unless ``journaled`` is false (a cache entry, which a
    failed command must not take with it)."""
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=folder)
    new = not os.path.lexists(path)
    try:
        os.fchmod(fd, 0o666 & ~_umask() if mode is None else mode)  # mkstemp creates 0600
        with os.fdopen(fd, "wb") as fh:
            _write(fh, data, tmp)
        os.replace(tmp, path)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError) and exc.filename in (None, tmp):
            raise OSError(exc.errno, exc.strerror, path) from None  # name the file, not its temporary
        raise
    if new and journaled:
        _created(path, False)


def atomic_write_text(path: str, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def json_safe(obj):
    """Replace non-finite floats by ``None`` (strict JSON has no inf/NaN; a ``diverged`` flag says why)."""
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def atomic_write_json(path: str, obj) -> None:
    """Write strict JSON (non-finite numbers as ``null``) atomically."""
    atomic_write_text(path, json.dumps(json_safe(obj), indent=2, allow_nan=False) + "\n")


def atomic_savez(path: str, **arrays) -> None:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


class RunLock:
    """An exclusive lock on a run directory: the file ``path`` holds ``"<pid> <host>"``.

    :meth:`acquire` creates it atomically (``O_CREAT | O_EXCL``). If it exists and names a live
    process on this host (other than this one) or a process on another host, acquiring fails with
    :class:`LockedError`; a lock whose process is gone (a run killed with ``kill -9``) is taken over.
    """

    def __init__(self, path: str):
        self.path = path
        self.held = False

    def _owner(self):
        try:
            with open(self.path) as fh:
                pid, host = fh.read().split()[:2]
            return int(pid), host
        except (OSError, ValueError):
            return None  # unreadable or half-written: treated as stale

    def acquire(self) -> RunLock:
        import socket

        me = f"{os.getpid()} {socket.gethostname()}\n"
        for _ in range(3):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                owner = self._owner()
                if owner is not None and owner[0] != os.getpid():
                    pid, host = owner
                    if host != socket.gethostname():
                        raise LockedError(
                            f"in use by process {pid} on {host} (lock {self.path}; delete it if that "
                            "process is gone)"
                        ) from None
                    if _alive(pid):
                        raise LockedError(f"in use by process {pid} (lock {self.path})") from None
                os.unlink(self.path)  # stale (dead owner) or our own: take it over
                continue
            try:
                with os.fdopen(fd, "wb") as fh:
                    _write(fh, me.encode(), self.path)
            except BaseException:
                os.unlink(self.path)  # no half-written lock left behind
                raise
            self.held = True
            return self
        raise LockedError(f"cannot take the lock {self.path}")

    def release(self) -> None:
        if self.held:
            self.held = False
            try:
                os.unlink(self.path)
            except FileNotFoundError:
                pass


class LockedError(RuntimeError):
    """The run directory is locked by another live process."""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True

"""Atomic file output: write to a temporary file in the same folder, fsync, then rename.

A reader (or a run killed with ``kill -9``) sees either the old file or the new one, never half.
"""

from __future__ import annotations

import io
import json
import os
import tempfile

import numpy as np


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str, data: bytes, mode: int | None = None) -> None:
    """Write ``data`` to ``path`` atomically, with file mode ``mode`` (default: 0666 less the umask)."""
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=folder)
    try:
        os.fchmod(fd, 0o666 & ~_umask() if mode is None else mode)  # mkstemp creates 0600
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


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
            with os.fdopen(fd, "w") as fh:
                fh.write(me)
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

"""Compile caches for jaxuw's programs (docs/guide/cache.md): JAX's persistent compilation cache,
and jaxuw's own cache of the GA evaluator's finished programs.

A paper GA compiles one XLA program per batch size (≈ 7 s of XLA and ≈ 3 s of tracing and lowering
each on a 2-core CPU). ``jaxuw`` on the command line calls :func:`enable` at start-up; the library
does not (it never changes a caller's global JAX settings), so in your own process call
``jaxuw.run.compile_cache.enable()`` once, before the first compilation. Two layers then apply:

* **JAX's persistent compilation cache** (``jax_compilation_cache_dir``): keyed by JAX on the
  lowered program, the JAX/XLA version and the device. It skips XLA's compilation, not the tracing
  and lowering that produce the key.
* **The program cache** (``<folder>/programs``, :func:`load_program` / :func:`store_program`): the
  evaluator's (:class:`jaxuw.sim.evaluator.PopulationEvaluator`: every tuner's, the gradient tuner's
  surrogate included) compiled programs,
  serialized (``jax.experimental.serialize_executable``) under a key of everything the program is
  built from — the SHA-256 of every source file of the installed ``jaxuw`` package, the
  configuration's sections and the exact bytes of the plant and task arrays, the batch size, the
  devices, the JAX, jaxlib, NumPy and Python versions, the backend's version, JAX's configuration
  flags, ``XLA_FLAGS`` and the CPU's model and feature flags — so a second identical run skips
  tracing too (a warm paper GA: 2.3 s instead of ≈ 10 s).
  Any change of jaxuw's code or of a setting gives a new key; an entry that cannot be read is
  deleted and the program built again (it is stored again only when XLA compiled it afresh, see
  :func:`compile_fresh`); a failed write (a full disk) only costs the next run the compilation.
  Single-process runs only (a ``jax.distributed`` run traces every program, without the program cache).
  The programs a process built or loaded stay in its memory too (the last :data:`IN_MEMORY`): a
  second evaluator of the same problem in one process (a resumed run, a notebook's next call) takes
  its program from there, without reading the file again.

**Integrity and safety.** Each program file starts with the SHA-256 of its contents, checked before
anything of it is unpickled or loaded: a damaged or truncated entry is deleted with a one-line note
and the program compiled again (loading a wrong executable can crash the process, so nothing
unverified is loaded). Entries are written atomically (a temporary file renamed into place), so two
processes writing the same entry never leave a broken one. A program file is a pickle and can run
code when loaded: the folder is created private (0700), and the cache is used only when the folder is
owned by you and not writable by others, and an entry only when its file is (else one note naming
the folder, and the cache is skipped).

**Size.** The folder (both layers) is kept under a limit, least recently used entries evicted first:
``[evaluator] cache_max_mb``, else ``$JAXUW_CACHE_MAX_MB``, else 2048 MB (≈ 1 MB per program, a new
set per jaxuw source version). ``jaxuw cache info`` shows the location, entries and size;
``jaxuw cache clear`` empties it.

Location: ``$JAXUW_CACHE_DIR``, else ``$XDG_CACHE_HOME/jaxuw``, else ``~/.cache/jaxuw``.
``JAXUW_COMPILE_CACHE=0`` turns both off; deleting the folder is always safe.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import platform
import shutil
import stat
import sys
import threading
import zlib
from collections import OrderedDict
from collections.abc import Callable, Sequence
from typing import Any

from jaxuw.run.io import atomic_write_bytes

#: the program cache's folder, set by :func:`enable` (``None``: off)
_PROGRAMS: str | None = None
_SOURCE_DIGEST: str | None = None
DEFAULT_MAX_MB = 2048.0
MAX_MB_ENV = "JAXUW_CACHE_MAX_MB"
_LIMIT_MB: float | None = None  # [evaluator] cache_max_mb, set by set_limit
_MAGIC = b"jaxuw-program-1\n"
#: how many programs a process keeps in memory, most recently used first (:func:`load_program`)
IN_MEMORY = 32
_MEMORY: OrderedDict = OrderedDict()  # key -> the compiled program
_NOTED: set = set()


def _note(message: str) -> None:
    """One line on stderr, once per message per process."""
    if message not in _NOTED:
        _NOTED.add(message)
        print(f"jaxuw: {message}", file=sys.stderr)


def set_limit(max_mb: float | None) -> None:
    """The folder's size limit in MB (``[evaluator] cache_max_mb``); ``None`` or 0: the environment's."""
    global _LIMIT_MB
    _LIMIT_MB = max_mb or None


def limit_bytes() -> int:
    """The size limit: :func:`set_limit`'s, else ``$JAXUW_CACHE_MAX_MB``, else 2048 MB."""
    mb = _LIMIT_MB
    if mb is None and os.environ.get(MAX_MB_ENV):
        try:
            mb = float(os.environ[MAX_MB_ENV])
            if not mb > 0:
                raise ValueError
        except ValueError:
            _note(
                f"{MAX_MB_ENV}={os.environ[MAX_MB_ENV]!r} is not a size in MB > 0; using {DEFAULT_MAX_MB:g} MB"
            )
            mb = None
    return int((mb or DEFAULT_MAX_MB) * 2**20)


def not_private(path: str) -> str | None:
    """Why ``path`` may not be trusted (not yours, or writable by others), or ``None``."""
    st = os.lstat(path)
    if stat.S_ISLNK(st.st_mode):
        st = os.stat(path)
    if hasattr(os, "getuid") and st.st_uid != os.getuid():
        return f"owned by another user (uid {st.st_uid})"
    if st.st_mode & 0o022:
        return "writable by others"
    return None


def cache_dir() -> str:
    """The cache folder (not created)."""
    if os.environ.get("JAXUW_CACHE_DIR"):
        return os.environ["JAXUW_CACHE_DIR"]
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "jaxuw")


def enabled_by_environment() -> bool:
    """False when ``JAXUW_COMPILE_CACHE`` is ``0``, ``false``, ``no`` or ``off``."""
    return os.environ.get("JAXUW_COMPILE_CACHE", "1").strip().lower() not in ("0", "false", "no", "off")


def enable(path: str | None = None) -> str | None:
    """Point JAX's persistent compilation cache at ``path`` (default :func:`cache_dir`) and cache every
    program, however fast it compiled. Returns the folder, or ``None`` when the environment turns the
    cache off or the folder cannot be created (then compiling simply happens every time)."""
    if not enabled_by_environment():
        return None
    path = path or cache_dir()
    try:
        os.makedirs(path, mode=0o700, exist_ok=True)  # (makedirs gives the mode to the last folder only)
        os.makedirs(os.path.join(path, "programs"), mode=0o700, exist_ok=True)
    except OSError:
        return None
    for folder in (path, os.path.join(path, "programs")):
        why = not_private(folder)
        if why:
            _note(
                f"compile cache skipped: {folder} is {why}, and a program file can run code when it is loaded "
                f"(chmod 700 it, or set JAXUW_CACHE_DIR to a folder of your own)"
            )
            return None
    import jax

    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    global _PROGRAMS
    _PROGRAMS = os.path.join(path, "programs")
    return path


def programs_dir() -> str | None:
    """The program cache's folder, or ``None`` when :func:`enable` has not turned it on."""
    return _PROGRAMS


def source_digest() -> str:
    """SHA-256 of every ``.py`` file of the installed ``jaxuw`` package (paths and contents)."""
    global _SOURCE_DIGEST
    if _SOURCE_DIGEST is None:
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        h = hashlib.sha256()
        for folder, dirs, files in os.walk(root):
            dirs.sort()
            for name in sorted(files):
                if name.endswith(".py"):
                    path = os.path.join(folder, name)
                    h.update(os.path.relpath(path, root).encode() + b"\0")
                    with open(path, "rb") as fh:
                        h.update(fh.read() + b"\0")
        _SOURCE_DIGEST = h.hexdigest()
    return _SOURCE_DIGEST


def _cpu() -> str:
    """The CPU's model name and feature flags (XLA compiles for the host's features)."""
    try:
        with open("/proc/cpuinfo") as fh:
            lines = [ln for ln in fh if ln.startswith(("model name", "flags", "Features", "CPU part"))]
        return "".join(sorted(set(lines)))
    except OSError:
        return platform.processor()


def tree_digest(tree) -> str:
    """SHA-256 of a pytree of arrays: its structure, and every leaf's dtype, shape and exact bytes
    (a ``repr`` of an array rounds and abbreviates it)."""
    import jax
    import numpy as np

    leaves, treedef = jax.tree_util.tree_flatten(tree)
    h = hashlib.sha256(repr(treedef).encode())
    for leaf in leaves:
        a = np.ascontiguousarray(leaf)
        h.update(f"{a.dtype}{a.shape}".encode() + a.tobytes())
    return h.hexdigest()


def program_key(*parts: Any) -> str:
    """The program cache's key of a program built from ``parts`` (their ``repr``) in this
    environment: jaxuw's sources, the JAX, jaxlib and Python versions, JAX's flags, ``XLA_FLAGS``,
    the machine and its CPU."""
    import jax
    import jaxlib
    import numpy

    flags = sorted(
        (k, v)
        for k, v in jax.config.values.items()
        if isinstance(v, (bool, int, float, str, type(None)))
        and "cache" not in k
        and not k.startswith(("jax_log", "jax_debug_log", "jax_explain"))
    )
    try:
        backend = jax.devices()[0].client.platform_version
    except Exception:
        backend = ""
    # numpy: the "random" RBF centres are drawn with numpy and become constants of the program
    env = (
        source_digest(),
        jax.__version__,
        jaxlib.__version__,
        numpy.__version__,
        backend,
        sys.version,
        platform.machine(),
        _cpu(),
        os.environ.get("XLA_FLAGS", ""),
        flags,
    )
    h = hashlib.sha256()
    for p in (*env, *parts):
        h.update(repr(p).encode() + b"\0")
    return h.hexdigest()


_HITS = threading.local()  # JAX persistent-cache hits in this thread (see compile_fresh)
_LISTENING = False


def _on_event(event: str, **kwargs) -> None:
    if event == "/jax/compilation_cache/cache_hits":
        _HITS.n = getattr(_HITS, "n", 0) + 1


def compile_fresh(lowered):
    """``(lowered.compile(), fresh)``: ``fresh`` is False when JAX's persistent cache supplied the
    executable. Only fresh executables go into the program cache: one that JAX loaded from its own
    cache serializes without all of its code (loading it again fails at its first call with
    "NOT_FOUND: Function … not found", jaxlib 0.10.2)."""
    global _LISTENING
    if not _LISTENING:
        import jax

        jax.monitoring.register_event_listener(_on_event)
        _LISTENING = True
    before = getattr(_HITS, "n", 0)
    compiled = lowered.compile()
    return compiled, getattr(_HITS, "n", 0) == before


def key_for(devices: Sequence[Any], *parts: Any) -> str | None:
    """:func:`program_key` of ``parts`` and ``devices`` when the program cache is on in a
    single-process run, else ``None`` (a ``jax.distributed`` run traces every program, without the program cache)."""
    import jax

    if _PROGRAMS is None or jax.process_count() > 1:
        return None
    return program_key(*parts, [(d.platform, d.device_kind, d.id) for d in devices])


def build(key: str | None, devices: Sequence[Any], lower: Callable[[], Any]):
    """``(program, loaded)``: the program stored under ``key``, else ``lower().compile()``, stored
    under ``key`` when XLA compiled it afresh (:func:`compile_fresh`) and kept in memory."""
    program = load_program(key, devices)
    if program is not None:
        return program, True
    program, fresh = compile_fresh(lower())
    if fresh:
        store_program(key, program)
    _remember(key, program)
    return program, False


def _remember(key: str | None, program) -> None:
    if key is None or _PROGRAMS is None:
        return
    _MEMORY[key] = program
    _MEMORY.move_to_end(key)
    while len(_MEMORY) > IN_MEMORY:
        _MEMORY.popitem(last=False)


def forget() -> None:
    """Drop the programs this process keeps in memory (the files stay): the next lookup reads the
    folder."""
    _MEMORY.clear()


def program_name(base: str) -> str:
    """``base`` with jaxuw's source digest appended while the program cache is on: a program's own
    name per jaxuw source, so that JAX's persistent cache never serves it from another jaxuw (only
    a fresh compilation is stored, :func:`compile_fresh`)."""
    return base if _PROGRAMS is None else f"{base}_{source_digest()[:12]}"


def load_program(key: str | None, devices: Sequence[Any]):
    """The compiled program stored under ``key`` for ``devices``, or ``None`` (off, absent, or not
    loadable: then the caller builds it)."""
    if _PROGRAMS is None or key is None:
        return None
    if key in _MEMORY:  # built or loaded by this process (the key includes the devices)
        _MEMORY.move_to_end(key)
        return _MEMORY[key]
    path = os.path.join(_PROGRAMS, key + ".pkl")
    try:
        with open(path, "rb") as fh:
            why = not_private(path)
            if why:
                _note(f"compile cache: {path} is {why}; not loaded")
                return None
            data = fh.read()
        head = len(_MAGIC) + 32
        if data[: len(_MAGIC)] != _MAGIC or hashlib.sha256(data[head:]).digest() != data[len(_MAGIC) : head]:
            _note(
                f"compile cache: {path} failed its checksum (damaged or truncated); deleted, compiling again"
            )
            os.unlink(path)
            return None
        os.utime(path)  # recently used: the last to be evicted
        payload, in_tree, out_tree = pickle.loads(zlib.decompress(data[head:]))
        from jax.experimental import serialize_executable

        program = serialize_executable.deserialize_and_load(
            payload, in_tree, out_tree, execution_devices=list(devices)
        )
        _remember(key, program)
        return program
    except FileNotFoundError:
        return None
    except Exception:  # written by another jaxlib, truncated by hand, …: drop it, the caller rebuilds it
        try:
            os.unlink(path)
        except OSError:
            pass
        return None


def has_custom_calls(compiled) -> bool:
    """Whether the optimized HLO of ``compiled`` calls a custom-call target (``True`` when it
    cannot be told)."""
    try:
        text = compiled.as_text()
    except Exception:
        return True
    return text is None or "custom_call_target=" in text


def store_program(key: str | None, compiled) -> bool:
    """Write ``compiled`` under ``key`` (atomically); ``False`` when off, when it could not be
    written, or when the program holds a custom call (a LAPACK solve, a host callback).

    A custom call's handler is set up while its operation is lowered; a process that loads the
    program without lowering anything never sets it up, and the first call crashes the process (a
    segmentation fault from LAPACK's ``lapack_dgetrf_ffi``, seen with JAX 0.10.2). Such a program
    is compiled afresh by every process instead."""
    if _PROGRAMS is None or key is None or has_custom_calls(compiled):
        return False

    try:
        from jax.experimental import serialize_executable

        data = zlib.compress(
            pickle.dumps(serialize_executable.serialize(compiled), protocol=pickle.HIGHEST_PROTOCOL), 1
        )
        os.makedirs(_PROGRAMS, mode=0o700, exist_ok=True)
        atomic_write_bytes(
            os.path.join(_PROGRAMS, key + ".pkl"),
            _MAGIC + hashlib.sha256(data).digest() + data,
            0o600,
            journaled=False,  # kept when the command that compiled it fails afterwards
        )
    except Exception:  # a full disk, a read-only folder, a program that cannot be serialized
        return False
    evict(os.path.dirname(_PROGRAMS))
    return True


def _entries(root: str):
    """(path, bytes, mtime) of every file under ``root``."""
    out = []
    for folder, _, files in os.walk(root):
        for name in files:
            path = os.path.join(folder, name)
            try:
                st = os.stat(path)
            except OSError:
                continue
            out.append((path, st.st_size, st.st_mtime))
    return out


def evict(root: str, limit: int | None = None) -> int:
    """Delete the least recently used files under ``root`` until it holds at most ``limit`` bytes
    (default :func:`limit_bytes`); returns how many were deleted."""
    limit = limit_bytes() if limit is None else limit
    entries = sorted(_entries(root), key=lambda e: e[2])
    total, gone = sum(e[1] for e in entries), 0
    for path, size, _ in entries:
        if total <= limit:
            break
        try:
            os.unlink(path)
            total, gone = total - size, gone + 1
        except OSError:
            pass
    return gone


def info(root: str | None = None) -> dict[str, Any]:
    """``jaxuw cache info``: the folder, its programs and JAX's entries (count, bytes) and the limit."""
    root = root or cache_dir()
    entries = _entries(root) if os.path.isdir(root) else []
    programs = [e for e in entries if os.path.dirname(e[0]) == os.path.join(root, "programs")]
    return {
        "location": root,
        "programs": len(programs),
        "programs_bytes": sum(e[1] for e in programs),
        "jax_entries": len(entries) - len(programs),
        "jax_bytes": sum(e[1] for e in entries) - sum(e[1] for e in programs),
        "bytes": sum(e[1] for e in entries),
        "limit_bytes": limit_bytes(),
        "on": enabled_by_environment(),
    }


def clear(root: str | None = None) -> dict[str, int]:
    """``jaxuw cache clear``: delete everything in the folder (the folder stays) and forget the
    programs in memory. Returns what went."""
    forget()
    root = root or cache_dir()
    entries = _entries(root) if os.path.isdir(root) else []
    for name in os.listdir(root) if os.path.isdir(root) else []:
        path = os.path.join(root, name)
        if os.path.isdir(path) and not os.path.islink(path):
            shutil.rmtree(path, ignore_errors=True)
        else:
            try:
                os.unlink(path)
            except OSError:
                pass
    return {"files": len(entries), "bytes": sum(e[1] for e in entries)}

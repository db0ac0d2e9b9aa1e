"""JAX's persistent compilation cache for jaxuw's programs (README "Compile cache").

A paper GA compiles one XLA program per batch size (≈ 2 s each on a 2-core CPU); with the cache a
second identical run loads them from disk instead. ``jaxuw`` on the command line calls
:func:`enable` at start-up; the library does not (it never changes a caller's global JAX settings),
so in your own process call ``jaxuw.run.compile_cache.enable()`` once, before the first compilation.

Location: ``$JAXUW_CACHE_DIR``, else ``$XDG_CACHE_HOME/jaxuw``, else ``~/.cache/jaxuw``.
``JAXUW_COMPILE_CACHE=0`` turns it off. Entries are keyed by JAX on the program, the JAX/XLA version
and the device, so a stale entry is never used; deleting the folder is always safe.
"""

from __future__ import annotations

import os
from typing import Optional


def cache_dir() -> str:
    """The cache folder (not created)."""
    if os.environ.get("JAXUW_CACHE_DIR"):
        return os.environ["JAXUW_CACHE_DIR"]
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "jaxuw")


def enabled_by_environment() -> bool:
    """False when ``JAXUW_COMPILE_CACHE`` is ``0``, ``false``, ``no`` or ``off``."""
    return os.environ.get("JAXUW_COMPILE_CACHE", "1").strip().lower() not in ("0", "false", "no", "off")


def enable(path: Optional[str] = None) -> Optional[str]:
    """Point JAX's persistent compilation cache at ``path`` (default :func:`cache_dir`) and cache every
    program, however fast it compiled. Returns the folder, or ``None`` when the environment turns the
    cache off or the folder cannot be created (then compiling simply happens every time)."""
    if not enabled_by_environment():
        return None
    path = path or cache_dir()
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:
        return None
    import jax

    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path

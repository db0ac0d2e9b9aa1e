"""Multi-process runs with JAX's own distributed runtime (``jax.distributed``).

Every process runs the same host loop (the GA is deterministic given its seed) and evaluates its
slice of the population on its local devices; the fitness of the whole population is gathered to
every process, so all of them take the same GA decisions. Process 0 alone touches the run
directory: it validates it, reads the checkpoint on resume and *broadcasts* it, and writes every
file. The other processes therefore need no shared file system.

Call :func:`initialize` once, before anything else uses JAX (the CLI does it for ``jaxuw tune
--coordinator …`` or ``--distributed``)::

    jaxuw.run.distributed.initialize("10.0.0.1:12355", num_processes=2, process_id=0)   # explicit
    jaxuw.run.distributed.initialize()   # JAXUW_* environment variables, else JAX's cluster detection (Slurm, …)

On CPU the collectives are Gloo's (``jax_cpu_collectives_implementation = "gloo"``).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from typing import Any

import numpy as np

from jaxuw.config import ConfigError

ENV_COORDINATOR = "JAXUW_COORDINATOR"
ENV_NUM_PROCESSES = "JAXUW_NUM_PROCESSES"
ENV_PROCESS_ID = "JAXUW_PROCESS_ID"


def initialize(
    coordinator: str | None = None, num_processes: int | None = None, process_id: int | None = None
) -> None:
    """``jax.distributed.initialize`` with jaxuw's defaults.

    Arguments left ``None`` come from ``JAXUW_COORDINATOR`` (``host:port``), ``JAXUW_NUM_PROCESSES``
    and ``JAXUW_PROCESS_ID``; if none of them is set either, JAX's cluster auto-detection decides
    (Slurm, Open MPI, …: ``jax.distributed.initialize()`` without arguments).
    """
    import jax

    coordinator = coordinator or os.environ.get(ENV_COORDINATOR) or None
    if num_processes is None and os.environ.get(ENV_NUM_PROCESSES):
        num_processes = int(os.environ[ENV_NUM_PROCESSES])
    if process_id is None and os.environ.get(ENV_PROCESS_ID):
        process_id = int(os.environ[ENV_PROCESS_ID])
    try:
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
    except Exception:  # pragma: no cover  (an installed JAX without the option)
        pass
    jax.distributed.initialize(
        coordinator_address=coordinator, num_processes=num_processes, process_id=process_id
    )


def process_count() -> int:
    import jax

    return jax.process_count()


def is_leader() -> bool:
    """True on process 0 (and in every single-process run): the process that writes files."""
    import jax

    return jax.process_index() == 0


def broadcast_bytes(payload: bytes | None) -> bytes:
    """Process 0's ``payload`` on every process (a no-op in a single-process run)."""
    if process_count() == 1:
        return payload or b""
    from jax.experimental import multihost_utils

    data = np.frombuffer(payload or b"", np.uint8) if is_leader() else np.zeros(0, np.uint8)
    n = int(multihost_utils.broadcast_one_to_all(np.int32(len(data))))
    buf = np.zeros(n, np.uint8)
    if is_leader():
        buf[:] = data
    return bytes(np.asarray(multihost_utils.broadcast_one_to_all(buf), np.uint8))


def any_process(flag: bool) -> bool:
    """True on every process when ``flag`` is True on any of them (a no-op in a single-process run):
    how the processes of one run agree to stop at the same iteration boundary."""
    if process_count() == 1:
        return bool(flag)
    from jax.experimental import multihost_utils

    return bool(np.any(multihost_utils.process_allgather(np.int32(bool(flag)))))


def on_leader(fn: Callable[[], Any]) -> Any:
    """Run ``fn`` on process 0 only; every process gets its (JSON-able) result, or raises the same
    :class:`~jaxuw.config.ConfigError` when ``fn`` raised one. Single process: just ``fn()``.

    This keeps host-side checks that touch files (run directory, resume) on the one process that owns
    the files, without leaving the other processes waiting forever when the check fails.
    """

    if process_count() == 1:
        return fn()
    msg = None
    if is_leader():
        try:
            msg = json.dumps({"ok": fn()})
        except ConfigError as exc:
            msg = json.dumps({"error": str(exc)})
        except BaseException as exc:  # the others must not wait forever: tell them, then re-raise here
            broadcast_bytes(json.dumps({"fatal": f"process 0 failed: {type(exc).__name__}: {exc}"}).encode())
            raise
    reply = json.loads(broadcast_bytes(msg.encode() if msg else None).decode())
    if "error" in reply:
        raise ConfigError(reply["error"])
    if "fatal" in reply:
        raise RuntimeError(reply["fatal"])
    return reply["ok"]

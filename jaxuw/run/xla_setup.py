"""XLA options a jaxuw process sets for itself before JAX's CPU backend starts.

The ``jaxuw`` CLI and the benchmark scripts call :func:`configure` first thing; the library never
does (a user's own process keeps its own flags). Four options:

* **one host device per usable core** (``jax_num_cpu_devices``), so that a population can be sharded
  over the cores;
* **one kernel per while loop**: ``XLA_FLAGS=--xla_backend_extra_options=``
  ``xla_cpu_small_while_loop_byte_threshold=N`` has XLA:CPU compile a while loop whose buffers hold
  fewer than N bytes as one kernel, instead of dispatching each of its ~60–220 fusions per iteration
  through its thread pool. With the fused step's stored stage values
  (:func:`loops_are_one_kernel`) a step of a small batch then takes about half the time
  (docs/performance.md). ``JAXUW_LOOP_KERNEL=0`` (or ``false``, ``off``, ``no``)
  leaves it off; a user's own ``--xla_backend_extra_options`` in ``XLA_FLAGS`` is left as it is;
* **512-bit vectors on a CPU with AVX-512** (:func:`cpu_has_avx512`): ``--xla_cpu_prefer_vector_width=512``.
  XLA:CPU vectorises for 256-bit registers by default; with 512 the (N,)-shaped RBF work of the fused
  step runs on 8 float64 lanes per instruction instead of 4: a GA call took 0.80–0.82× the time and the
  default tune's run part 0.78–0.87× on a Sapphire Rapids VM, with the same fitness bits
  (docs/performance.md). A ``--xla_cpu_prefer_vector_width`` of your own in
  ``XLA_FLAGS`` (e.g. ``=256``, XLA's default) is left as it is;
* **XLA:CPU's elemental fusion emitter** on the jaxlib versions known to have the flag
  (:data:`FUSION_EMITTER_JAXLIB`): ``--xla_cpu_use_fusion_emitters=false``. XLA's MLIR fusion
  emitters spend more time compiling the fused step's hundreds of small fusions than the elemental
  emitter does (which compiles one QSRK5 step in about 0.7× the time), and the compiled loop runs
  as fast, with the same fitness bits (docs/performance.md). XLA aborts the process on a flag it
  does not know, hence the version check. A ``--xla_cpu_use_fusion_emitters`` of your own is left
  as it is.

XLA reads ``XLA_FLAGS`` once, when its CPU backend starts, so :func:`configure` must run before the
first JAX computation; afterwards it changes nothing.
"""

from __future__ import annotations

import importlib.metadata
import os
import re

LOOP_KERNEL_OPTION = "xla_cpu_small_while_loop_byte_threshold"
LOOP_KERNEL_ENV = "JAXUW_LOOP_KERNEL"
LOOP_KERNEL_BYTES = 1 << 30  # every loop of a GA-sized program (and of a 1024-chromosome one)
#: the smallest threshold for which :func:`loops_are_one_kernel` counts the option as set (the GA's
#: 16-chromosome program needs ≈ 1.4e6, docs/performance.md)
MIN_LOOP_KERNEL_BYTES = 1 << 21
_OFF = ("0", "false", "off", "no")
VECTOR_WIDTH_FLAG = "xla_cpu_prefer_vector_width"
FUSION_EMITTER_FLAG = "xla_cpu_use_fusion_emitters"
#: the jaxlib (major, minor) versions whose XLA knows ``--xla_cpu_use_fusion_emitters``
FUSION_EMITTER_JAXLIB = ((0, 10),)


def loops_are_one_kernel() -> bool:
    """Whether this process's ``XLA_FLAGS`` asks XLA:CPU to compile while loops of up to at least
    ``MIN_LOOP_KERNEL_BYTES`` as one kernel (``--xla_backend_extra_options=…
    xla_cpu_small_while_loop_byte_threshold=N``, as :func:`configure` sets it). XLA reads the flag
    when its CPU backend starts. Under it the fused step's stored stage values
    (``sim.stage_values = "stored"``, :class:`jaxuw.sim.kernel.FusedStepper`) are the fast form."""
    m = re.search(LOOP_KERNEL_OPTION + r"=([0-9.eE+]+)", os.environ.get("XLA_FLAGS", ""))
    try:
        return m is not None and float(m.group(1)) >= MIN_LOOP_KERNEL_BYTES
    except ValueError:
        return False


def cpu_has_avx512(cpuinfo: str = "/proc/cpuinfo") -> bool:
    """Whether the CPU advertises AVX-512 (the ``avx512f`` flag of Linux's ``/proc/cpuinfo``;
    False where that file cannot be read)."""
    try:
        with open(cpuinfo) as fh:
            return any(line.startswith("flags") and "avx512f" in line.split() for line in fh)
    except OSError:
        return False


def knows_fusion_emitter_flag(version: str | None = None) -> bool:
    """Whether the installed jaxlib (or ``version``, e.g. ``"0.10.2"``) is one of
    :data:`FUSION_EMITTER_JAXLIB`, whose XLA accepts ``--xla_cpu_use_fusion_emitters``."""
    if version is None:
        try:
            version = importlib.metadata.version("jaxlib")
        except importlib.metadata.PackageNotFoundError:  # pragma: no cover  (no jaxlib: no JAX either)
            return False
    m = re.match(r"(\d+)\.(\d+)", version)
    return m is not None and (int(m.group(1)), int(m.group(2))) in FUSION_EMITTER_JAXLIB


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity: what Slurm's --cpus-per-task grants)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover  (not Linux)
        return os.cpu_count() or 1


def _backend_started() -> bool:
    try:
        from jax._src import xla_bridge

        return bool(xla_bridge.backends_are_initialized())
    except Exception:  # pragma: no cover  (another JAX version: assume not started)
        return False


def configure(devices: int | None = None) -> None:
    """Set this process's XLA options (module docstring): ``devices`` host devices (default: one per
    usable core; kept when ``XLA_FLAGS`` already forces a count), unless ``JAXUW_LOOP_KERNEL=0``
    one kernel per while loop, on an AVX-512 CPU 512-bit vectors, and on a known jaxlib the
    elemental fusion emitter. Does nothing once JAX's backend has started."""
    if _backend_started():
        return
    flags = os.environ.get("XLA_FLAGS", "")
    add = []
    off = os.environ.get(LOOP_KERNEL_ENV, "1").strip().lower() in _OFF
    if not off and "xla_backend_extra_options" not in flags:
        add.append(f"--xla_backend_extra_options={LOOP_KERNEL_OPTION}={LOOP_KERNEL_BYTES}")
    if VECTOR_WIDTH_FLAG not in flags and cpu_has_avx512():
        add.append(f"--{VECTOR_WIDTH_FLAG}=512")
    if FUSION_EMITTER_FLAG not in flags and knows_fusion_emitter_flag():
        add.append(f"--{FUSION_EMITTER_FLAG}=false")
    if add:
        os.environ["XLA_FLAGS"] = " ".join([flags, *add]).strip()
    if "xla_force_host_platform_device_count" in flags:
        return
    import jax

    try:
        jax.config.update("jax_num_cpu_devices", max(1, devices or usable_cores()))
    except Exception:  # pragma: no cover  (an older JAX)
        pass

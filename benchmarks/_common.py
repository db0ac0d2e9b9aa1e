"""Shared helpers of the benchmark scripts: machine description and JSON output."""

import contextlib
import json
import os
import platform
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:  # so that `tests.numpy_twin` (the one NumPy twin) is importable
    sys.path.insert(0, ROOT)


def use_devices(n):
    """Give this process the ``jaxuw`` CLI's XLA options (:func:`jaxuw.run.xla_setup.configure`):
    ``n`` host devices (default: one per core) and one kernel per loop (``JAXUW_LOOP_KERNEL=0``: not).
    Call before any JAX computation."""
    from jaxuw.run import xla_setup

    xla_setup.configure(n or None)


def machine():
    import jax
    import numpy as np

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next(l.split(":", 1)[1].strip() for l in fh if l.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "numpy": np.__version__,
        "devices": [str(d) for d in jax.devices()],
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
    }


def write_json(path, data):
    if path:
        with open(path, "w") as fh:
            json.dump({"machine": machine(), **data}, fh, indent=2)
        print(f"wrote {path}")


def timed_evaluation(cfg, population, chromosomes=None):
    """A compiled ``PopulationEvaluator`` for ``population`` chromosomes (random valid ones, seed 0, unless
    given), run once to warm up and once timed. Returns ``(evaluator, run_s)``; compile time is
    ``evaluator.compile_s``, apart from ``run_s``."""
    import time

    import numpy as np

    from jaxuw.opt import ga as GA
    from jaxuw.sim.evaluator import PopulationEvaluator

    ev = PopulationEvaluator(cfg, population)
    chrom = GA.random_valid(np.random.default_rng(0), population, 9) if chromosomes is None else chromosomes
    chrom = GA.chromosomes_to_gains(chrom, cfg.ga, len(cfg.plant.m_dry))
    ev(chrom)
    t0 = time.perf_counter()
    ev(chrom)
    return ev, time.perf_counter() - t0


def alternate_workers(procs, batches, repeat):
    """Ask each worker process of the dict (``name: Popen`` reading a batch size per line on stdin and
    answering with the seconds of one call) for every batch size in turn, ``repeat`` times, so that
    the machine's drift hits all alike; then close them. Returns {name: {batch: [seconds per call]}}."""
    times = {name: {b: [] for b in batches} for name in procs}
    for _ in range(repeat):
        for b in batches:
            for name, p in procs.items():
                p.stdin.write(f"{b}\n")
                p.stdin.flush()
                times[name][b].append(float(p.stdout.readline()))
    for p in procs.values():
        p.stdin.close()
        p.wait()
    return times


@contextlib.contextmanager
def baseline_tree(rev: str, prog: str):
    """A detached git worktree of ``rev`` in a temporary folder, for the duration of the block (one
    line and exit 1 when it cannot be checked out). Yields (the worktree, the temporary folder)."""
    tmp = tempfile.mkdtemp(prefix=f"jaxuw-{prog}-")
    base = os.path.join(tmp, "baseline")
    try:
        subprocess.run(
            ["git", "worktree", "add", "--detach", base, rev],
            cwd=ROOT,
            check=True,
            capture_output=True,
            text=True,
        )
    except (OSError, subprocess.CalledProcessError) as exc:
        sys.exit(f"{prog}: error: cannot check out {rev!r} ({exc})")
    try:
        yield base, tmp
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", base], cwd=ROOT, capture_output=True)

"""Test configuration: float64 everywhere (as in diffrax/equinox), and shared helpers."""

import contextlib
import io
import os
import shutil
import sys
import tempfile
from typing import NamedTuple

import jax
import numpy as np
import pytest

from jaxuw.run import xla_setup  # noqa: E402

# the CLI's XLA options: two host devices, as the CLI gives itself on this 2-core machine, so sharded
# code paths are tested, and one kernel per loop (so the fused step stores its stage values);
# tests/test_kernel.py checks the library's default process (neither) in a subprocess
xla_setup.configure(2)
jax.config.update("jax_enable_x64", True)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: one persistent compile cache for the suite: the in-process tests here and the CLI subprocesses
#: (run_cli) share it, so a program compiled once (a small GA's evaluator, say) is loaded after that
TEST_CACHE = os.path.join(tempfile.gettempdir(), "jaxuw-test-compile-cache")
from jaxuw.run import compile_cache  # noqa: E402

os.environ.setdefault("JAXUW_CACHE_DIR", TEST_CACHE)  # the in-process CLI (cli) and its subprocesses
compile_cache.enable(os.environ["JAXUW_CACHE_DIR"])


def pytest_collection_modifyitems(config, items):
    """Each fixture that makes runs once per worker is made once per test run: the tests that use
    :func:`shared_runs` form one ``xdist_group`` and the tests that share a fixture of module scope
    another per module, and ``--dist loadgroup`` (pyproject.toml) sends each group to one worker. A
    test that names its group itself keeps it (:data:`SMALL_SURROGATE`)."""
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        if info is None or item.get_closest_marker("xdist_group") is not None:
            continue
        if "shared_runs" in info.names_closure:
            item.add_marker(pytest.mark.xdist_group("shared-runs"))
            continue
        scopes = {d[-1].scope for n, d in info.name2fixturedefs.items() if d and n in info.names_closure}
        if "module" in scopes:
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


def _batched(gains, plant, task, ctrl, sim):
    from jaxuw.sim.rollout import rollout_metrics

    return jax.vmap(lambda g: rollout_metrics(g, plant, task, ctrl, sim))(gains)


#: ``jit(vmap(rollout_metrics))`` over a batch of gains (leading axis on every leaf), one compiled
#: call per configuration for every test of a worker (the library's batch evaluator is
#: :class:`jaxuw.sim.evaluator.PopulationEvaluator`)
metrics_batch = jax.jit(_batched)


def random_gains(rng, size):
    """Gains drawn from the GA's search box (integer genes 1..511, γ = v/512)."""
    import jaxuw

    v = rng.integers(2, 512, size=(size, 7))
    return jaxuw.Gains(
        K1=v[:, 0] * 1.0,
        K2=v[:, 1] * 1.0,
        psi=v[:, 2] * 1.0,
        gamma=v[:, 3:5] / 512.0,
        mu=v[:, 5] * 1.0,
        B=v[:, 6] * 1.0,
    )


class CliRun(NamedTuple):
    """What ``jaxuw ARGS`` gave: its exit code and everything it printed."""

    returncode: int
    stdout: str
    stderr: str


def cli(args, cwd=None, env=None) -> CliRun:
    """``jaxuw ARGS`` in this process: :func:`jaxuw.cli.main` with stdout and stderr captured, run in
    ``cwd`` with ``env`` added to the environment (both restored afterwards). The same code as the
    console entry point below ``sys.exit``, without a fresh ``import jax`` and a fresh trace of every
    program; an exception that escapes ``main`` fails the test (a subprocess would print a traceback).
    ``run_cli`` is for the tests where a process is the point (signals, kill -9, the entry point)."""
    from jaxuw.cli import main

    out, err = io.StringIO(), io.StringIO()
    here = os.getcwd()
    saved = {k: os.environ.get(k) for k in env or {}}
    try:
        os.environ.update(env or {})
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main([str(a) for a in args])
            except SystemExit as exc:  # argparse's --help and --version
                code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    finally:
        os.chdir(here)
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return CliRun(code, out.getvalue(), err.getvalue())


def run_cli(args, cwd=None, timeout=600, env=None):
    """Run ``python -m jaxuw`` in a subprocess; returns the CompletedProcess."""
    import subprocess

    e = dict(os.environ)
    e.setdefault("JAXUW_CACHE_DIR", TEST_CACHE)
    e.update(env or {})
    return subprocess.run(
        [sys.executable, "-m", "jaxuw", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=e,
    )


def wait_for_generations(out, n, proc, timeout=120):
    """Whether the run in ``out`` checkpointed ``n`` generations while ``proc`` was still running
    (polled every 20 ms, for at most ``timeout`` seconds)."""
    import time

    import numpy as np

    ck = os.path.join(out, "checkpoint.npz")
    t0 = time.time()
    while time.time() - t0 < timeout:
        if proc.poll() is not None:
            return False
        if os.path.exists(ck):
            try:
                with np.load(ck) as z:
                    if len(z["populations"]) >= n:
                        return True
            except Exception:
                pass
        time.sleep(0.02)
    return False


def signal_mid_run(args, out, sig, generations=2):
    """Start ``python -m jaxuw ARGS --out OUT``, send it ``sig`` once its checkpoint holds
    ``generations`` generations (asserting that it was still running then), at an arbitrary moment
    within the next, and return ``(returncode, stdout, stderr)``. The process starts with SIGINT at
    its default even where this one ignores it (a suite started in the background: a child inherits
    an ignored SIGINT, and Python then leaves Ctrl-C ignored)."""
    import signal
    import subprocess
    import time

    import numpy as np

    env = dict(os.environ)
    env.setdefault("JAXUW_CACHE_DIR", TEST_CACHE)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        proc = subprocess.Popen(
            [sys.executable, "-m", "jaxuw", *args, "--out", str(out)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
    finally:
        signal.signal(signal.SIGINT, previous)
    assert wait_for_generations(str(out), generations, proc), "run ended before it could be signalled"
    time.sleep(np.random.default_rng().uniform(0, 0.05))  # an arbitrary moment within a generation
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=60)
    return proc.returncode, stdout, stderr


def kill_mid_run(args, out, generations=2):
    """Start ``python -m jaxuw ARGS --out OUT`` and kill -9 it once its checkpoint holds ``generations``
    generations (:func:`signal_mid_run`)."""
    import signal

    code, _, stderr = signal_mid_run(args, out, signal.SIGKILL, generations)
    assert code == -9, stderr


# ---------------------------------------------------------------------------------------------------
# One canonical small problem for the suite: a 1-s task on the uniform 0.5-ms RK4 grid, a 6 × 5 GA and
# one compiled batch (adaptive batch sizes are tested where they are the point, in test_tune). Tests
# that do not need a problem of their own use it, so its programs are compiled once per worker and
# loaded from the suite's program cache after that.

SMALL_CONFIG = {
    "task": {"duration": 1.0, "eval_window": 0.5},
    "sim": {"dt": 5e-4, "policy": "uniform"},
    "ga": {"population": 6, "generations": 5},
    "evaluator": {"adaptive_batch": False},
}
#: the same problem as CLI flags (``jaxuw tune SMALL_ARGS``; ``simulate``/``compare`` take SIM_ARGS)
SIM_ARGS = [
    "--duration",
    "1",
    "--dt",
    "0.0005",
    "--set",
    "sim.policy=uniform",
    "--set",
    "task.eval_window=0.5",
]
SMALL_ARGS = [
    "--population",
    "6",
    "--generations",
    "5",
    *SIM_ARGS,
    "--set",
    "evaluator.adaptive_batch=false",
    "--no-progress",
]


#: the tests that build the canonical problem's gradient-surrogate program (one of the suite's costliest
#: compilations, ~20 s) run on one worker, so it is compiled once and loaded after that
SMALL_SURROGATE = pytest.mark.xdist_group("small-surrogate")


def small_config(**ga):
    """:data:`SMALL_CONFIG` as a validated Config, with ``ga`` fields replaced."""
    from jaxuw.config import from_dict

    return from_dict({**SMALL_CONFIG, "ga": {**SMALL_CONFIG["ga"], **ga}})


class SharedRuns(NamedTuple):
    """Run directories made once per test run (its users run on one worker, see
    :func:`pytest_collection_modifyitems`): read them, or :func:`copy_run` them to change them."""

    finished: str  # the canonical tune (seed 0), all 5 generations
    stopped: str  # the same run stopped after 2 generations (its resume must give ``finished``)
    digital: str  # examples/digital.toml's sampled loop on the canonical task, 6 × 3, finished


@pytest.fixture(scope="session")
def shared_runs(tmp_path_factory) -> SharedRuns:
    root = tmp_path_factory.mktemp("shared-runs")
    finished, stopped, digital = (str(root / n) for n in ("finished", "stopped", "digital"))
    for argv in (
        ["tune", *SMALL_ARGS, "--out", finished],
        ["tune", *SMALL_ARGS, "--out", stopped, "--stop-after", "2"],
        [
            "tune",
            "--config",
            os.path.join(ROOT, "examples", "digital.toml"),
            *SMALL_ARGS,
            "--generations",
            "3",
            "--out",
            digital,
        ],
    ):
        r = cli(argv)
        assert r.returncode == 0, r.stderr
    return SharedRuns(finished, stopped, digital)


def copy_run(src: str, dst) -> str:
    """A private copy of a shared run directory (for a test that changes it)."""
    shutil.copytree(src, str(dst))
    return str(dst)

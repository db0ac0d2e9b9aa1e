"""Test configuration: float64 everywhere (as in diffrax/equinox), and shared helpers."""

import os
import sys
import tempfile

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

compile_cache.enable(os.environ.get("JAXUW_CACHE_DIR", TEST_CACHE))


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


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


def kill_mid_run(args, out, generations=2):
    """Start ``python -m jaxuw ARGS --out OUT`` and kill -9 it once its checkpoint holds ``generations``
    generations (asserting that it was still running then)."""
    import signal
    import subprocess

    from tests.test_tune import _wait_for_generations

    env = dict(os.environ)
    env.setdefault("JAXUW_CACHE_DIR", TEST_CACHE)
    proc = subprocess.Popen(
        [sys.executable, "-m", "jaxuw", *args, "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    assert _wait_for_generations(str(out), generations, proc), "run ended before it could be killed"
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    assert proc.returncode == -9

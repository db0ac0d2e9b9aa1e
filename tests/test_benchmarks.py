"""The benchmark scripts a user runs: each prints its help, and the rollout and start-up benchmarks run end to end.

Each script runs in this process as ``python benchmarks/NAME.py ARGS`` would run it: its file executed
as ``__main__`` with ``benchmarks/`` first on ``sys.path`` and ``ARGS`` in ``sys.argv``."""

import contextlib
import io
import os
import runpy
import sys

import pytest

from tests.conftest import ROOT

BENCHMARKS = os.path.join(ROOT, "benchmarks")
SCRIPTS = sorted(f for f in os.listdir(BENCHMARKS) if f.endswith(".py") and not f.startswith("_"))


def _run(script, *args):
    """(exit code, stdout, stderr) of ``python benchmarks/SCRIPT ARGS``, run in this process."""
    out, err = io.StringIO(), io.StringIO()
    argv, path = sys.argv, list(sys.path)
    sys.argv = [os.path.join(BENCHMARKS, script), *map(str, args)]
    sys.path.insert(0, BENCHMARKS)  # what running the file as a script does
    code = 0
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                runpy.run_path(sys.argv[0], run_name="__main__")
            except SystemExit as exc:  # argparse's --help, or the script's own exit code
                code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    finally:
        sys.argv, sys.path[:] = argv, path
    return code, out.getvalue(), err.getvalue()


@pytest.mark.parametrize("script", SCRIPTS)
def test_every_benchmark_has_help(script):
    assert 1 <= len(SCRIPTS) <= 10
    code, out, err = _run(script, "--help")
    assert code == 0 and "usage:" in out, (script, err[-2000:])


@pytest.mark.slow
def test_the_rollout_benchmark_runs(tmp_path):
    out = tmp_path / "rollout.json"
    code, stdout, stderr = _run("rollout_walltime.py", "--duration", "12", "--devices", "1", "--json", out)
    assert code == 0, stderr[-2000:]
    assert "one 12-s rollout" in stdout and out.exists()


@pytest.mark.slow  # three fresh processes
def test_the_startup_benchmark_runs(tmp_path):
    out = tmp_path / "startup.json"
    code, stdout, stderr = _run("startup.py", "--rounds", "1", "--json", out)
    assert code == 0, stderr[-2000:]
    assert "jaxuw --version" in stdout and "ml_dtypes" in stdout and out.exists()

"""The benchmark scripts a user runs: each prints its help, and the rollout benchmark runs end to end."""

import os
import subprocess
import sys

import pytest

from tests.conftest import ROOT

SCRIPTS = sorted(
    f for f in os.listdir(os.path.join(ROOT, "benchmarks")) if f.endswith(".py") and not f.startswith("_")
)


def _run(args, timeout):
    return subprocess.run(
        [sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout, check=False
    )


@pytest.mark.slow
def test_every_benchmark_has_help():
    assert 1 <= len(SCRIPTS) <= 8
    for script in SCRIPTS:
        r = _run([os.path.join("benchmarks", script), "--help"], 120)
        assert r.returncode == 0 and "usage:" in r.stdout, (script, r.stderr[-2000:])


@pytest.mark.slow
def test_the_rollout_benchmark_runs(tmp_path):
    out = tmp_path / "rollout.json"
    r = _run(
        ["benchmarks/rollout_walltime.py", "--duration", "12", "--devices", "1", "--json", str(out)], 600
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert "one 12-s rollout" in r.stdout and out.exists()

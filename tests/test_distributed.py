"""Multi-process tuning with jax.distributed: two processes on 127.0.0.1 (CPU, Gloo collectives).

Two processes × 1 device run the same per-device program as one process × 2 devices, and their
files are identical to it (bitwise); one process × 1 device agrees within 1e-6 relative (XLA compiles
a per-device batch of 8 and of 4 differently; see test_sharding.py).
"""

import csv
import json
import os
import socket
import subprocess
import sys

import numpy as np
import pytest

from tests.conftest import ROOT, cli, wait_for_generations

GA_ARGS = [
    "--duration",
    "0.5",
    "--set",
    "task.eval_window=0.25",
    "--dt",
    "5e-4",
    "--set",
    "sim.policy=uniform",
    "--population",
    "5",
    "--generations",
    "4",
    "--set",
    "evaluator.adaptive_batch=false",  # one program per device count: these tests are not about sizes
    "--no-progress",
]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _two_processes(args, timeout=300):
    """Run ``jaxuw tune ARGS`` as processes 0 and 1 of a 2-process job; returns their results."""
    port = _free_port()
    env = {**os.environ, "PYTHONPATH": ROOT}
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "jaxuw",
                "tune",
                *args,
                "--coordinator",
                f"127.0.0.1:{port}",
                "--num-processes",
                "2",
                "--process-id",
                str(i),
            ],
            cwd=ROOT,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(2)
    ]
    out = []
    for p in procs:
        try:
            so, se = p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            for q in procs:
                q.kill()
            raise
        out.append((p.returncode, so, se))
    return out


def _ours(stdout):
    return [ln for ln in stdout.splitlines() if not ln.startswith("[Gloo]")]


def _history(run):
    """history.csv without the wall-time column."""
    with open(os.path.join(run, "history.csv")) as fh:
        return [{k: v for k, v in row.items() if k != "wall_s"} for row in csv.DictReader(fh)]


def _best(run):
    with open(os.path.join(run, "best.json")) as fh:
        return json.load(fh)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("dist")
    # one process (this one) on 1 and on 2 devices
    one = [cli(["tune", *GA_ARGS, "--devices", str(k), "--out", str(d / f"p1d{k}")]) for k in (1, 2)]
    for r in one:
        assert r.returncode == 0, r.stderr
    # two processes, interrupted cleanly after 2 generations and resumed by two fresh processes
    two = str(d / "p2")
    first = _two_processes([*GA_ARGS, "--devices", "1", "--out", two, "--stop-after", "2"])
    assert [r[0] for r in first] == [0, 0], first
    # only process 0 reports (Gloo itself prints a connection line on each process)
    assert "--resume" in first[0][1] and _ours(first[1][1]) == []
    second = _two_processes(["--devices", "1", "--resume", two, "--no-progress"])
    assert [r[0] for r in second] == [0, 0], second
    return d


@pytest.mark.slow  # two-process jax.distributed runs
def test_two_processes_equal_one_process_on_two_devices(runs):
    assert _best(runs / "p2") == _best(runs / "p1d2")
    assert _history(runs / "p2") == _history(runs / "p1d2")
    with open(runs / "p2" / "timing.json") as fh:
        timing = json.load(fh)
    assert timing["processes"] == 2 and timing["devices"] == 2
    assert len(timing["earlier_calls"]) == 1  # the resumed call kept the first one's timing


@pytest.mark.slow  # two-process jax.distributed runs
def test_two_processes_match_one_device_within_tolerance(runs):
    a, b = _best(runs / "p2"), _best(runs / "p1d1")
    assert a["chromosome"] == b["chromosome"]
    np.testing.assert_allclose(a["fitness"], b["fitness"], rtol=1e-6)
    ha, hb = _history(runs / "p2"), _history(runs / "p1d1")
    for ra, rb in zip(ha, hb):
        np.testing.assert_allclose(
            [float(ra[k]) for k in ("best", "mean", "worst")],
            [float(rb[k]) for k in ("best", "mean", "worst")],
            rtol=1e-6,
        )


@pytest.mark.slow  # two-process jax.distributed runs
def test_only_process_0_writes(runs):
    names = sorted(os.listdir(runs / "p2"))
    assert names == [
        "best.json",
        "checkpoint.npz",
        "checkpoint.prev.npz",
        "config.toml",
        "history.csv",
        "manifest.json",
        "population.npz",
        "timing.json",
    ]


@pytest.mark.slow  # two-process jax.distributed runs
def test_an_error_on_process_0_reaches_every_process(tmp_path):
    res = _two_processes(["--devices", "1", "--resume", str(tmp_path / "missing")], timeout=120)
    for code, _, err in res:
        assert code == 2, err
        assert "no run directory" in err and "Traceback" not in err


@pytest.mark.parametrize(
    "flags, field",
    [
        (["--num-processes", "0"], "--num-processes"),
        (["--coordinator", "localhost"], "--coordinator"),
        (["--num-processes", "2", "--process-id", "2"], "--process-id"),
    ],
)
def test_bad_distributed_flags_are_one_line(tmp_path, flags, field):
    r = cli(["tune", *flags, "--out", str(tmp_path / "run")], cwd=tmp_path)
    assert r.returncode == 2 and field in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow  # two-process jax.distributed runs
def test_a_signal_to_one_process_stops_every_process_at_one_generation(tmp_path):
    """SIGTERM to process 1 alone: both processes stop at the same generation boundary (exit 143) with
    one checkpoint, and two fresh processes resume it to the uninterrupted run's result."""
    import signal
    import time

    args = [
        "--duration",
        "2",
        "--set",
        "task.eval_window=0.5",
        "--dt",
        "5e-4",
        "--set",
        "sim.policy=uniform",
        "--population",
        "5",
        "--generations",
        "30",
        "--seed",
        "3",
        "--set",
        "evaluator.adaptive_batch=false",
        "--no-progress",
    ]
    ref = tmp_path / "ref"
    r = cli(["tune", *args, "--devices", "2", "--out", str(ref)])  # the uninterrupted run, in this process
    assert r.returncode == 0, r.stderr
    cut, port = tmp_path / "cut", _free_port()
    env = {**os.environ, "PYTHONPATH": ROOT}
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "jaxuw",
                "tune",
                *args,
                "--devices",
                "1",
                "--out",
                str(cut),
                "--coordinator",
                f"127.0.0.1:{port}",
                "--num-processes",
                "2",
                "--process-id",
                str(i),
            ],
            cwd=ROOT,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(2)
    ]
    try:
        assert wait_for_generations(str(cut), 2, procs[0], timeout=240), (
            "run ended before it could be signalled"
        )
        time.sleep(0.05)
        procs[1].send_signal(signal.SIGTERM)
        results = [p.communicate(timeout=120) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    assert [p.returncode for p in procs] == [143, 143], results
    with np.load(cut / "checkpoint.npz") as z:
        assert 2 <= len(z["populations"]) < 30
    second = _two_processes(["--devices", "1", "--resume", str(cut), "--no-progress"])
    assert [r[0] for r in second] == [0, 0], second
    assert _best(str(cut)) == _best(str(ref)) and _history(str(cut)) == _history(str(ref))

"""Faults a user meets: a full disk, two runs on one directory, a restart over results, damaged files,
gains outside the design conditions. Each ends in one line (exit 2) or a warning, never a traceback."""

import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time

import numpy as np
import pytest

from jaxuw.opt.tune import tune
from tests.conftest import run_cli
from tests.test_tune import SMALL_ARGS, small

pytestmark = pytest.mark.slow  # CLI runs under injected faults and signals

DISK_FULL = textwrap.dedent("""
    import errno, sys
    import jaxuw.opt.record as T  # the module that writes checkpoints, for every method
    calls = []
    def full(path, **arrays):
        calls.extend([path] if path.endswith("checkpoint.npz") else [])
        if len(calls) > 2:  # the third checkpoint finds the disk full
            raise OSError(errno.ENOSPC, "No space left on device", path + ".tmp")
        return real(path, **arrays)
    real, T.atomic_savez = T.atomic_savez, full
    from jaxuw.cli import main
    sys.exit(main(sys.argv[1:]))
""")


def test_disk_full_is_one_line_and_resume_gives_the_uninterrupted_result(tmp_path):
    out = tmp_path / "run"
    env = dict(os.environ)
    env.setdefault(
        "JAXUW_CACHE_DIR", os.path.join(tempfile.gettempdir(), "jaxuw-test-compile-cache")
    )  # as run_cli
    r = subprocess.run(
        [sys.executable, "-c", DISK_FULL, "tune", *SMALL_ARGS, "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip()
    assert len(line.splitlines()) == 1 and "Traceback" not in line, line
    assert "No space left on device" in line and "checkpoint.npz holds 2 of 5 generations" in line
    assert f"jaxuw tune --resume {out}" in line
    assert not any(n.endswith(".tmp") or n == ".jaxuw.lock" for n in os.listdir(out))
    r = run_cli(["tune", "--resume", str(out)])
    assert r.returncode == 0, r.stderr
    ref = tune(small(seed=0))
    best = json.loads((out / "best.json").read_text())
    assert best["chromosome"] == ref.best_chromosome and best["fitness"] == ref.best_fitness
    assert np.array_equal(np.load(out / "population.npz")["chromosomes"], ref.populations)


def test_a_second_run_on_a_locked_directory_exits_2_and_a_stale_lock_is_taken_over(tmp_path):
    """Two `jaxuw tune --resume DIR` at once: the second exits 2 naming the first; after the first is
    killed (kill -9: its lock stays behind, its pid is gone) a resume takes the lock over."""
    out = tmp_path / "run"
    long = [
        "--population",
        "6",
        "--generations",
        "400",
        "--duration",
        "1",
        "--dt",
        "0.0005",
        "--set",
        "sim.policy=uniform",
        "--set",
        "task.eval_window=0.5",
        "--no-progress",
    ]
    assert run_cli(["tune", *long, "--out", str(out), "--stop-after", "1"]).returncode == 0
    assert ".jaxuw.lock" not in os.listdir(out)  # released at the end of a run
    env = dict(os.environ)
    env.setdefault("JAXUW_CACHE_DIR", os.path.join(tempfile.gettempdir(), "jaxuw-test-compile-cache"))
    first = subprocess.Popen(
        [sys.executable, "-m", "jaxuw", "tune", "--resume", str(out), "--no-progress"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        deadline = time.time() + 120
        while not (out / ".jaxuw.lock").exists():
            assert first.poll() is None and time.time() < deadline, "the first run never took the lock"
            time.sleep(0.05)
        r = run_cli(["tune", "--resume", str(out), "--no-progress"])
        assert first.poll() is None, "the first run ended before the second started"
        assert r.returncode == 2 and f"in use by process {first.pid}" in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1
    finally:
        first.kill()
        first.communicate()
    assert (out / ".jaxuw.lock").exists()  # kill -9 leaves it behind ...
    r = run_cli(["tune", "--resume", str(out), "--no-progress", "--stop-after", "1"])
    assert r.returncode == 0, r.stderr  # ... and a later run takes it over
    assert ".jaxuw.lock" not in os.listdir(out)


def test_simulate_out_refuses_a_non_empty_folder_unless_forced(tmp_path):
    out = tmp_path / "sim"
    out.mkdir()
    (out / "fig06_convergence.png").write_text("an earlier run's")
    args = ["simulate", "--duration", "0.05", "--set", "task.eval_window=0.02", "--out", str(out)]
    r = run_cli(args)
    assert r.returncode == 2 and "is not empty" in r.stderr and "--force" in r.stderr
    assert os.listdir(out) == ["fig06_convergence.png"]
    r = run_cli([*args, "--force"])
    assert r.returncode == 0, r.stderr
    assert {"metrics.json", "trace.npz"} <= set(os.listdir(out))


def test_resume_without_checkpoint_over_results_is_refused(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "config.toml").write_text("[ga]\nseed = 0\n")
    (out / "best.json").write_text("{}")
    r = run_cli(["tune", "--resume", str(out)])
    assert r.returncode == 2 and "has no checkpoint.npz but holds best.json" in r.stderr, r.stderr
    assert sorted(os.listdir(out)) == ["best.json", "config.toml"]


def test_damaged_checkpoint_is_reported_once(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "config.toml").write_text("[ga]\nseed = 0\n")
    (out / "checkpoint.npz").write_bytes(b"not a zip file")
    r = run_cli(["tune", "--resume", str(out)])
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "checkpoint.npz: damaged (not a checkpoint: not a zip archive)" in r.stderr, r.stderr


def test_simulate_warns_about_gains_outside_the_design_conditions(tmp_path):
    r = run_cli(
        [
            "simulate",
            "--gains",
            "K1=0,K2=0.5,psi=470,gamma1=0.5,gamma2=0.05,mu=47,B=27",
            "--duration",
            "0.05",
            "--set",
            "task.eval_window=0.02",
        ]
    )
    assert r.returncode == 0, r.stderr
    warn = [line for line in r.stderr.splitlines() if "warning" in line]
    assert len(warn) == 1 and "K1 > 0 (got 0)" in warn[0] and "K2 > 1 (got 0.5)" in warn[0]
    r = run_cli(["simulate", "--gains", "paper-ga", "--duration", "0.05", "--set", "task.eval_window=0.02"])
    assert r.returncode == 0 and "warning" not in r.stderr


@pytest.mark.parametrize(
    "module,args,extra",
    [
        ("optax", ["tune", "--method", "gradient", "--out", "run"], "tuners"),
        ("matplotlib", ["compare", "--out", "run"], "plots"),
    ],
)
def test_a_missing_optional_dependency_names_its_extra(tmp_path, module, args, extra):
    code = f"import sys; sys.modules[{module!r}] = None; from jaxuw.cli import main; sys.exit(main({args!r}))"
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=tmp_path
    )
    assert r.returncode == 2 and f"pip install 'jaxuw[{extra}]'" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and os.listdir(tmp_path) == []


def test_first_contact_messages():
    r = run_cli([])
    assert r.returncode == 2 and r.stderr.startswith("usage: jaxuw") and "name a command" in r.stderr
    r = run_cli(["--version"])
    assert r.returncode == 0 and r.stdout.startswith("jaxuw ")
    assert len(run_cli(["plot", "--help"]).stdout.split("\n\n")[1]) > 40  # a description per subcommand
    from jaxuw.cli.parser import build_parser

    for name, sub in build_parser()._subparsers._group_actions[0].choices.items():
        assert sub.description and len(sub.description) > 40, name

"""`jaxuw simulate`: outputs and bad input (one line, exit 2, nothing written)."""

import json
import os

import numpy as np
import pytest

from tests.conftest import SIM_ARGS, cli, run_cli

SHORT = SIM_ARGS  # the canonical 1-s task: 0.5-ms uniform grid, 0.5-s window


def test_simulate_writes_metrics_and_trace(tmp_path):
    out = tmp_path / "run"
    r = cli(["simulate", "--gains", "paper-ga", "--out", str(out), *SHORT])
    assert r.returncode == 0, r.stderr
    assert "fitness" in r.stdout
    m = json.loads((out / "metrics.json").read_text())
    for key in (
        "max_abs_e1_window",
        "max_abs_do_error_window",
        "fitness",
        "diverged",
        "gains",
        "config",
        "jaxuw_version",
    ):
        assert key in m
    assert len(m["max_abs_e1_window"]) == 2 and m["diverged"] is False and np.isfinite(m["fitness"])
    # the window is task.eval_window (0.5 s here): no metric name or label carries another length
    assert not [k for k in m if "last" in k] and "max|e1|, last 0.5 s" in r.stdout, (list(m), r.stdout)
    assert m["gains"] == {
        "K1": 1.0,
        "K2": 19.0,
        "psi": 470.0,
        "gamma1": 0.5625,
        "gamma2": 0.0566,
        "mu": 47.0,
        "B": 27.0,
    }
    assert m["config"]["task"]["duration"] == 1.0 and m["config"]["sim"]["dt"] == 0.0005
    tr = np.load(out / "trace.npz")
    for key in ("t", "phi", "phi_d", "dphi", "tau", "f_dis", "fhat", "ftilde", "e1", "v_w"):
        assert tr[key].shape[0] == tr["t"].shape[0] > 10
    assert not [p for p in os.listdir(out) if p.endswith(".tmp")]


def test_simulate_pd_and_explicit_gains(tmp_path):
    r = cli(
        ["simulate", "--controller", "pd", "--pd-gains", "Kp=70,Kv=30", "--out", str(tmp_path / "pd"), *SHORT]
    )
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "pd" / "metrics.json").read_text())
    assert m["controller"] == "pd" and m["gains"] == {"Kp": 70.0, "Kv": 30.0}
    r = cli(
        [
            "simulate",
            "--gains",
            "K1=5,K2=20,psi=400,gamma1=0.5,gamma2=0.05,mu=40,B=20",
            "--out",
            str(tmp_path / "man"),
            *SHORT,
        ]
    )
    r2 = cli(["simulate", "--gains", "paper-manual", "--out", str(tmp_path / "man2"), *SHORT])
    assert r.returncode == 0 and r2.returncode == 0, r.stderr + r2.stderr
    a = json.loads((tmp_path / "man" / "metrics.json").read_text())
    b = json.loads((tmp_path / "man2" / "metrics.json").read_text())
    assert a["fitness"] == b["fitness"]


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--gains", "K9=1"], "--gains: unknown key 'K9' (allowed: K1, K2, psi, gamma1, gamma2, mu, B)"),
        (["--gains", "k1=5"], "did you mean K1?"),
        (["--gains", "gamma3=0.5"], "--gains: unknown key 'gamma3'"),  # a 2-link arm has two γ
        (["--gains", "K1=abc"], "must be a number"),
        (["--gains", "fastest"], "--gains"),
        (["--pd-gains", "Kq=1"], "pd_gains.Kq"),
        (["--dt", "0"], "--dt (sim.dt): must be > 0"),
        (["--dt", "-0.001"], "--dt (sim.dt): must be > 0"),
        (["--dt", "abc"], "--dt"),
        (["--duration", "5"], "--duration (task.duration): must be >= task.eval_window"),
        (["--set", "plant.length=[0.35,-0.31]"], "plant.length: must be > 0"),
        (["--set", "plant.m_dry=[0,1]"], "plant.m_dry: must be > 0"),
        (["--set", "plant.radius=0.1"], "plant.radius: must be a list of numbers"),
        (["--set", "plant.colour=1"], "unknown key 'plant.colour'"),
        (["--set", "sim.integrator=rk7"], "sim.integrator: must be one of"),
        (["--controller", "lqr"], "invalid choice"),
        (["--controller", "pd", "--gains", "paper-manual"], "takes --pd-gains"),
        (["--out", "/proc/forbidden/x"], "--out: cannot write"),
    ],
)
def test_simulate_bad_input_exits_2_with_one_line(tmp_path, args, needle):
    r = cli(["simulate", *args], cwd=tmp_path)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], r.stderr
    assert "Traceback" not in r.stderr
    assert os.listdir(tmp_path) == []


def test_unwritable_out_writes_nothing(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = cli(["simulate", "--out", str(blocker / "sub"), *SHORT])
    assert r.returncode == 2 and "--out" in r.stderr
    assert sorted(os.listdir(tmp_path)) == ["file"]


def test_malformed_config_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[plant]\ncd = = 1\n")
    r = cli(["simulate", "--config", str(bad)])
    assert r.returncode == 2 and "line 2" in r.stderr and "column" in r.stderr


def test_atomic_writes_get_the_usual_file_mode(tmp_path):
    from jaxuw.run.io import atomic_write_text

    p = tmp_path / "x.txt"
    atomic_write_text(str(p), "hello")
    mask = os.umask(0)
    os.umask(mask)
    assert p.read_text() == "hello" and (p.stat().st_mode & 0o777) == (0o666 & ~mask)


@pytest.mark.slow
def test_conditioning_flag_reports_the_spread_and_the_compile_cache_is_written(tmp_path):
    """In a CLI process with its own JAXUW_CACHE_DIR: the cache is written there."""
    out, cache = tmp_path / "run", tmp_path / "cache"
    r = run_cli(
        ["simulate", "--gains", "paper-ga", "--conditioning", "--out", str(out), *SHORT],
        env={"JAXUW_CACHE_DIR": str(cache)},
    )
    assert r.returncode == 0, r.stderr
    assert cache.is_dir() and any(cache.iterdir())
    assert "fitness spread, 1e-12 rad" in r.stdout and "well-conditioned" in r.stdout
    c = json.loads((out / "metrics.json").read_text())["conditioning"]
    assert c["delta_rad"] == 1e-12 and len(c["fitness"]) == 5 and 0 <= c["spread"] < 1e-6
    r = cli(["simulate", "--controller", "pd", "--conditioning", *SHORT])
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--conditioning" in r.stderr


@pytest.mark.slow
def test_compile_cache_can_be_turned_off(tmp_path):
    """A CLI process with JAXUW_COMPILE_CACHE=0 writes no cache."""
    off = tmp_path / "off"
    r = run_cli(["simulate", *SHORT], env={"JAXUW_CACHE_DIR": str(off), "JAXUW_COMPILE_CACHE": "0"})
    assert r.returncode == 0, r.stderr
    assert not off.exists()

"""`jaxuw compare` / `jaxuw plot`: every figure written, a finite row per controller, bad input."""

import json
import os

import numpy as np
import pytest

from jaxuw.config import from_dict
from jaxuw.report.compare import compare
from tests.conftest import run_cli

SCENARIO = ["--duration", "2", "--dt", "0.0005", "--set", "sim.policy=uniform", "--set", "task.eval_window=1"]
FIGURES = [
    "fig05_current",
    "fig07_08_tracking",
    "fig09_10_disturbance",
    "fig11_torques",
    "fig12_errors_ga_vs_manual",
    "fig14_torques_ga_vs_manual",
    "fig15_16_pd_vs_proposed",
]


def check_rows(rows):
    assert [r["controller"] for r in rows] == ["GA-tuned", "paper-manual", "PD"]
    for r in rows:
        for key in ("max_abs_e1_last10", "max_abs_do_error_last10", "tau_peak", "tau_rms"):
            assert len(r[key]) == 2 and np.isfinite(r[key]).all()
        assert np.isfinite(r["fitness"]) and r["diverged"] is False


def test_compare_api_writes_everything(tmp_path):
    cfg = from_dict({"task": {"duration": 2.0, "eval_window": 1.0}, "sim": {"dt": 5e-4, "policy": "uniform"}})
    res = compare(cfg, out=str(tmp_path))
    check_rows(res["rows"])
    for stem in FIGURES:
        for ext in ("png", "pdf"):
            assert (tmp_path / f"{stem}.{ext}").stat().st_size > 1000
    data = json.loads((tmp_path / "comparison.json").read_text())
    check_rows(data["rows"])
    md = (tmp_path / "comparison.md").read_text()
    assert md.count("\n| ") == 4  # header + 3 controllers
    # the PD baseline tracks far worse than the proposed controller
    assert res["rows"][2]["max_abs_e1_last10"][0] > 10 * res["rows"][0]["max_abs_e1_last10"][0]


def test_tune_then_compare_and_plot_cli(tmp_path):
    run = tmp_path / "run"
    r = run_cli(
        ["tune", "--population", "4", "--generations", "3", *SCENARIO, "--no-progress", "--out", str(run)]
    )
    assert r.returncode == 0, r.stderr
    out = tmp_path / "cmp"
    r = run_cli(["compare", "--gains-file", str(run / "best.json"), *SCENARIO, "--out", str(out)])
    assert r.returncode == 0, r.stderr
    assert "GA-tuned" in r.stdout and "max|e1|" in r.stdout and "\\|" not in r.stdout  # a plain table
    again = run_cli(["compare", "--gains-file", str(run / "best.json"), *SCENARIO, "--out", str(out)])
    assert again.returncode == 2 and "is not empty" in again.stderr and "--force" in again.stderr
    for stem in FIGURES + ["fig06_convergence"]:
        assert (out / f"{stem}.png").stat().st_size > 1000 and (out / f"{stem}.pdf").stat().st_size > 1000
    rows = json.loads((out / "comparison.json").read_text())["rows"]
    check_rows(rows)
    best = json.loads((run / "best.json").read_text())
    assert rows[0]["gains"] == best["gains"]
    r = run_cli(["plot", str(run)])
    assert r.returncode == 0, r.stderr
    for stem in ("fig06_convergence", "fig07_08_tracking", "fig09_10_disturbance", "fig11_torques"):
        assert (run / "figures" / f"{stem}.png").stat().st_size > 1000


@pytest.mark.parametrize(
    "args,needle",
    [
        (["compare", "--gains-file", "missing.json"], "--gains-file: no such file"),
        (["plot", "not-a-run"], "RUN_DIR: no such folder 'not-a-run'"),
        (["compare", "--dt", "-1"], "--dt (sim.dt)"),
    ],
)
def test_compare_plot_bad_input(tmp_path, args, needle):
    r = run_cli(args, cwd=tmp_path)
    assert r.returncode == 2 and needle in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert os.listdir(tmp_path) == []


def test_reproduce_paper_script_quick(tmp_path):
    import subprocess
    import sys

    from tests.conftest import ROOT

    r = subprocess.run(
        [
            sys.executable,
            os.path.join(ROOT, "scripts", "reproduce_paper.py"),
            "--quick",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    rep = (tmp_path / "REPORT.md").read_text()
    assert "8.14e-04" in rep or "0.000814" in rep
    why = rep.split("## Why the numbers differ")[1].split("## Figures")[0]
    bullets = [line for line in why.splitlines() if line.startswith("- **")]
    names = [b.split("**")[1] for b in bullets]
    assert names[:4] == ["Tracking error.", "PD ratio.", "Torques.", "GA vs manual."]
    # the calibration study is quoted when its CSV is there (the committed docs/calibration.csv)
    assert ("Calibration." in names) == os.path.exists(os.path.join(ROOT, "docs", "calibration.csv"))
    for stem in FIGURES + ["fig06_convergence"]:
        assert f"({stem}.png)" in rep and (tmp_path / f"{stem}.png").stat().st_size > 1000


def test_compare_and_plot_reject_bad_files_before_writing(tmp_path):
    (tmp_path / "adir").mkdir()
    (tmp_path / "bad.json").write_text(
        '{"gains": {"K1": 1, "K2": 19, "psi": 470, "gamma1": 0.5, "gamma2": 0.05, "mu": 0, "B": 27}}'
    )
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.toml").write_text("[ga]\nseed = 0\n")  # a run folder without best.json
    before = sorted(os.listdir(tmp_path))
    for args, needle in [
        (["compare", "--gains-file", "adir", "--out", "o"], "--gains-file: cannot read"),
        (["compare", "--gains-file", "bad.json", "--out", "o"], "gains.mu: must be > 0"),
        (["plot", "run"], "RUN_DIR: no such file"),
    ]:
        r = run_cli(args, cwd=tmp_path)
        assert r.returncode == 2 and needle in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert sorted(os.listdir(tmp_path)) == before and os.listdir(run) == ["config.toml"]


def test_plotting_leaves_the_matplotlib_backend_alone():
    import subprocess
    import sys

    code = (
        "import matplotlib; before = matplotlib.get_backend(); import jaxuw.report.plotting, matplotlib.pyplot as plt; "
        "assert matplotlib.get_backend() == before, matplotlib.get_backend(); "
        "import numpy as np, tempfile; d = tempfile.mkdtemp(); "
        "jaxuw.report.plotting.convergence([{'generation': 0, 'best': 1.0, 'mean': 2.0}, "
        "{'generation': 1, 'best': 0.5, 'mean': 90.0}], d); assert plt.get_fignums() == []"
    )
    r = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "MPLBACKEND": "svg"},
    )
    assert r.returncode == 0, r.stderr

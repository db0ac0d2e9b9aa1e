"""`jaxuw compare` / `jaxuw plot`: every figure written, a finite row per controller, bad input."""

import json
import os
import re
from pathlib import Path

import numpy as np
import pytest

from jaxuw.report.compare import compare
from tests.conftest import SIM_ARGS, cli, copy_run, run_cli, small_config

FIGURES = [
    "fig05_current",
    "fig07_08_tracking",
    "fig09_10_disturbance",
    "fig11_torques",
    "fig12_errors_ga_vs_manual",
    "fig14_torques_ga_vs_manual",
    "fig15_16_pd_vs_proposed",
]


def check_rows(rows, ga="paper-GA"):
    """Three finite rows; the GA gains are the paper's (``paper-GA``) or a run's (``tuned (this run)``)."""
    assert [r["controller"] for r in rows] == [ga, "paper-manual", "PD"]
    for r in rows:
        for key in ("max_abs_e1_window", "max_abs_do_error_window", "tau_peak", "tau_rms"):
            assert len(r[key]) == 2 and np.isfinite(r[key]).all()
        assert np.isfinite(r["fitness"]) and r["diverged"] is False


@pytest.mark.slow
def test_compare_api_writes_everything(tmp_path):
    res = compare(small_config(), out=str(tmp_path))  # the canonical task (SIM_ARGS)
    check_rows(res["rows"])
    for stem in FIGURES:
        for ext in ("png", "pdf"):
            assert (tmp_path / f"{stem}.{ext}").stat().st_size > 1000
    data = json.loads((tmp_path / "comparison.json").read_text())
    check_rows(data["rows"])
    md = (tmp_path / "comparison.md").read_text()
    assert (
        md.count("\n| ") == 8
    )  # two tables (the maxima and torques, the objective terms): header + 3 controllers
    # the PD baseline tracks far worse than the proposed controller
    assert res["rows"][2]["max_abs_e1_window"][0] > 10 * res["rows"][0]["max_abs_e1_window"][0]


@pytest.mark.slow
def test_tune_then_compare_and_plot_cli(tmp_path, shared_runs):
    """A tuned run's gains through ``jaxuw compare`` and its figures through ``jaxuw plot`` (each in a
    CLI process)."""
    run = Path(copy_run(shared_runs.finished, tmp_path / "run"))  # jaxuw tune SMALL_ARGS (SIM_ARGS' task)
    out = tmp_path / "cmp"
    r = run_cli(["compare", "--gains-file", str(run / "best.json"), *SIM_ARGS, "--out", str(out)])
    assert r.returncode == 0, r.stderr
    assert "tuned (this run)" in r.stdout and "paper-GA" not in r.stdout  # the run's gains, not the paper's
    assert "max|e1|" in r.stdout and "\\|" not in r.stdout  # a plain table
    again = cli(["compare", "--gains-file", str(run / "best.json"), *SIM_ARGS, "--out", str(out)])
    assert again.returncode == 2 and "is not empty" in again.stderr and "--force" in again.stderr
    for stem in FIGURES + ["fig06_convergence"]:
        assert (out / f"{stem}.png").stat().st_size > 1000 and (out / f"{stem}.pdf").stat().st_size > 1000
    rows = json.loads((out / "comparison.json").read_text())["rows"]
    check_rows(rows, ga="tuned (this run)")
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
    r = cli(args, cwd=tmp_path)
    assert r.returncode == 2 and needle in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert os.listdir(tmp_path) == []


@pytest.mark.slow
def test_reproduce_paper_script_quick(tmp_path, capsys):
    """scripts/reproduce_paper.py --quick (its main, in this process): tune, compare and REPORT.md."""
    import importlib.util

    from tests.conftest import ROOT

    spec = importlib.util.spec_from_file_location(
        "reproduce_paper", os.path.join(ROOT, "scripts", "reproduce_paper.py")
    )
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    assert script.main(["--quick", "--out", str(tmp_path)]) == 0
    assert "REPORT.md" in capsys.readouterr().out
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
    # the run's own gains are "tuned (this run)"; the paper's published ones "paper-GA"
    assert "GA-tuned" not in rep and "| tuned (this run) |" in rep and "paper-GA" in rep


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
        r = cli(args, cwd=tmp_path)
        assert r.returncode == 2 and needle in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert sorted(os.listdir(tmp_path)) == before and os.listdir(run) == ["config.toml"]


@pytest.mark.slow  # a fresh process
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


def synthetic_trace(scale, n=500):
    """A trace dict like simulate(trace=True)'s: e1(0) = 0 exactly, errors of size ``scale``."""
    t = np.linspace(0.0, 10.0, n)
    e1 = scale * np.stack([np.sin(t), 0.5 * np.sin(1.3 * t)], axis=1)
    phi_d = np.stack([3 * np.sin(0.5 * t), 3 * np.cos(0.5 * t)], axis=1)
    tau = np.stack([10 * np.sin(t), 2 * np.cos(t)], axis=1)
    tau[0] = (500.0, -80.0)  # the start-up spike
    return {
        "t": t,
        "phi_d": phi_d,
        "phi": phi_d - e1,
        "e1": e1,
        "tau": tau,
        "f_dis": tau,
        "fhat": tau + 1e-3,
        "ftilde": np.full_like(tau, -1e-3) * np.sin(t)[:, None],
        "v_w": np.ones((n, 2)),
    }


def test_one_layout_for_both_files_gives_matplotlibs_tight_png(tmp_path, monkeypatch):
    """``_save`` lays a figure out once for its PNG and PDF: the PNG is, pixel for pixel, the one
    ``savefig(bbox_inches="tight")`` gives (which lays the figure out and measures it again for each
    file), and the PDF has that figure's page size, for a log-scale figure with a legend outside."""
    import io

    from PIL import Image

    from jaxuw.report import plotting

    figs = {}
    monkeypatch.setattr(plotting, "_save", lambda fig, folder, stem: figs.setdefault(stem, fig) and [])
    traces = {"tuned (this run)": synthetic_trace(1e-8), "paper-manual": synthetic_trace(1e-5)}
    plotting.error_comparison(traces, str(tmp_path / "ref"), "errors", "GA vs manual")
    ref = {}
    for ext in ("png", "pdf"):
        buf = io.BytesIO()
        figs["errors"].savefig(buf, format=ext, dpi=plotting.DPI, bbox_inches="tight")
        ref[ext] = buf.getvalue()
    monkeypatch.undo()
    png, pdf = plotting.error_comparison(traces, str(tmp_path / "one"), "errors", "GA vs manual")
    ours, theirs = Image.open(png).convert("RGBA"), Image.open(io.BytesIO(ref["png"])).convert("RGBA")
    assert ours.size == theirs.size and np.array_equal(np.asarray(ours), np.asarray(theirs))
    media = lambda data: re.search(rb"MediaBox \[([^\]]*)\]", data).group(1)  # noqa: E731
    with open(pdf, "rb") as fh:
        assert media(fh.read()) == media(ref["pdf"])


def test_figures_log_floor_legends_off_the_curves_and_plain_titles(tmp_path, monkeypatch):
    """Log |error| axes start at the data's floor (1st percentile), not at the 1e-16 of e1(0) = 0;
    each figure has one legend, outside every axes; titles carry no working notes; the run's gains
    are labelled "tuned (this run)"."""
    from matplotlib.text import Text

    from jaxuw.report import plotting

    figs = {}
    monkeypatch.setattr(plotting, "_save", lambda fig, folder, stem: figs.setdefault(stem, fig) and [])
    traces = {
        "tuned (this run)": synthetic_trace(1e-8),
        "paper-manual": synthetic_trace(1e-5),
        "PD": synthetic_trace(1e-1),
    }
    plotting.all_figures(traces, str(tmp_path))
    assert set(figs) == set(FIGURES)
    for stem, fig in figs.items():
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        texts = [t.get_text() for t in fig.findobj(Text)]
        assert not [t for t in texts if "fitted" in t or "GA-tuned" in t or ";" in t], (stem, texts)
        for ax in fig.axes:
            if ax.get_yscale() == "log":
                lows = [np.abs(line.get_ydata()).min() for line in ax.get_lines()]
                assert ax.get_ylim()[0] > 1e-12 and ax.get_ylim()[0] == pytest.approx(min(lows)), stem
        if stem == "fig05_current":
            continue
        assert [ax.get_legend() for ax in fig.axes] == [None] * len(fig.axes) and len(fig.legends) == 1, stem
        box = fig.legends[0].get_window_extent(renderer)
        assert not [ax for ax in fig.axes if box.overlaps(ax.get_window_extent(renderer))], stem
        labels = [t.get_text() for t in fig.legends[0].get_texts()]
        assert stem == "fig09_10_disturbance" or any("tuned (this run)" in la for la in labels), (
            stem,
            labels,
        )
    # the 1st percentile of |e1| of the tuned gains, far above round-off
    floor = plotting.log_floor([traces["tuned (this run)"]["e1"][:, 0]])
    assert 1e-11 < floor < 1e-9
    assert plotting.log_floor([np.zeros(5)]) is None

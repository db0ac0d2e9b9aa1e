"""scripts/calibrate_paper.py: the scoring against the paper's facts, and a --quick run's report (its
``main(argv)`` called in this process, as ``python scripts/calibrate_paper.py ARGV`` runs it)."""

import csv
import importlib.util
import math
import os

import numpy as np
import pytest

from tests.conftest import ROOT

spec = importlib.util.spec_from_file_location(
    "calibrate_paper", os.path.join(ROOT, "scripts", "calibrate_paper.py")
)
cal = importlib.util.module_from_spec(spec)
spec.loader.exec_module(cal)


def facts(e1, tau, pd_e1, ga_fit=1.0, manual_fit=2.0, bad=False):
    one = lambda **k: {"bad": bad, **k}  # noqa: E731
    return {
        "ga": one(e1=np.array(e1), peak=np.array(tau), fitness=ga_fit),
        "manual": one(fitness=manual_fit),
        "pd": one(e1=np.array(pd_e1)),
    }


def test_score_is_the_worst_factor_against_the_paper():
    e1 = np.array(cal.PAPER["e1"])
    exact = cal.score(facts(e1, cal.PAPER["tau"], 20 * e1))
    assert exact["distance"] == pytest.approx(1.0) and exact["ga_better"]
    off = cal.score(facts(e1, (7.5, 4.5), 20 * e1))  # τ2 3× the bound: the worst fact
    assert off["distance"] == pytest.approx(3.0) and off["worst_fact"] == "tau_2"
    low = cal.score(facts(e1 / 5, cal.PAPER["tau"], 20 * e1))  # errors 5× smaller, so PD ratio 100
    assert low["distance"] == pytest.approx(5.0)
    assert math.isinf(
        cal.score(facts(e1, cal.PAPER["tau"], 20 * e1, ga_fit=3.0))["distance"]
    )  # GA not better
    assert math.isinf(cal.score(facts(e1, cal.PAPER["tau"], 20 * e1, bad=True))["distance"])


def test_model_hypotheses_set_the_documented_fields():
    from jaxuw.config import Config

    cfg = cal.model_config(
        Config(), dict(drag="πR²/10", added_mass="off", inertia="1/12", gravity="net", dphi0="desired")
    )
    p = cfg.plant
    assert (p.cd, p.drag_area, p.ca, p.inertia_factor, p.net_weight) == (
        pytest.approx(0.082),
        "disc",
        0.0,
        pytest.approx(1 / 12),
        1.0,
    )
    np.testing.assert_allclose(cfg.task.dphi0, (1.5, 0.0), atol=1e-15)


@pytest.mark.slow  # the calibration study's quick run, twice
def test_quick_study_writes_a_consistent_report(tmp_path):
    assert cal.main(["--quick", "--out", str(tmp_path)]) == 0
    md = (tmp_path / "CALIBRATION.md").read_text()
    for section in (
        "## Hypotheses",
        "## Conclusion",
        "## jaxuw's defaults",
        "## Best combinations",
        "## Every combination",
    ):
        assert section in md
    with open(tmp_path / "calibration.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 8  # 4 models × 2 solvers (RK4 converged, Dopri5)
    assert {r["solver"] for r in rows} == set(cal.QUICK["solvers"])
    for row in rows:  # the distance is the worst of the six factors it reports
        if row["distance"] != "inf":
            worst = max(float(row[f"x_{k}"]) for k in cal.FACT_NAMES)
            assert float(row["distance"]) == pytest.approx(worst)
    # the converged solver's two defaults-like models agree with jaxuw.simulate
    ref = [
        r for r in rows if r["solver"] == "RK4 converged" and r["drag"] == "2Rl" and r["added_mass"] == "on"
    ]
    assert len(ref) == 1
    import jaxuw
    from jaxuw.config import from_dict

    # "RK4 converged" is jaxuw's multirate grid with the RK4 0.1-ms window step (the grid docs/calibration.csv used)
    sim = jaxuw.simulate(
        jaxuw.PAPER_GA,
        config=from_dict(
            {
                "task": {"duration": 2.0, "eval_window": 1.0},
                "sim": {"window_integrator": "rk4", "window_dt": 1e-4},
            }
        ),
    )
    np.testing.assert_allclose(
        [float(ref[0]["e1_1"]), float(ref[0]["e1_2"])], sim.metrics["max_abs_e1_window"], rtol=1e-9
    )
    # the solver hypothesis is live: at ode45's tolerances the DO-error metric (so the fitness) is far
    # from the converged one, while the tracking error agrees to ~1e-6
    dop = [
        r for r in rows if r["solver"].startswith("Dopri5") and r["drag"] == "2Rl" and r["added_mass"] == "on"
    ][0]
    assert float(dop["ga_fitness"]) > 2 * float(ref[0]["ga_fitness"])
    assert float(dop["e1_1"]) == pytest.approx(float(ref[0]["e1_1"]), rel=1e-4)
    # a sampled controller joins the study without rerunning the others (--merge)
    assert cal.main(["--quick", "--merge", "--solvers", "Sampled 1 kHz", "--out", str(tmp_path)]) == 0
    with open(tmp_path / "calibration.csv", newline="") as fh:
        merged = list(csv.DictReader(fh))
    assert len(merged) == 12 and {r["solver"] for r in merged} == {*cal.QUICK["solvers"], "Sampled 1 kHz"}
    assert sorted(
        map(str, merged[:0] + [r for r in merged if r["solver"] != "Sampled 1 kHz"]), key=str
    ) == sorted(map(str, rows), key=str)  # the other solvers' rows as they were
    samp = [
        r for r in merged if r["solver"] == "Sampled 1 kHz" and r["drag"] == "2Rl" and r["added_mass"] == "on"
    ][0]
    digital = jaxuw.simulate(
        jaxuw.PAPER_GA,
        config=from_dict({"task": {"duration": 2.0, "eval_window": 1.0}, "controller": {"rate_hz": 1000.0}}),
    )
    np.testing.assert_allclose(
        [float(samp["e1_1"]), float(samp["e1_2"])], digital.metrics["max_abs_e1_window"], rtol=1e-9
    )
    assert "Sampled 1 kHz" in (tmp_path / "CALIBRATION.md").read_text()


def test_bad_arguments_exit_2(tmp_path, capsys):
    code = cal.main(["--out", str(tmp_path), "--solvers", "RK9"])
    err = capsys.readouterr().err
    assert code == 2 and "--solvers: unknown 'RK9'" in err and os.listdir(tmp_path) == []


def test_report_explanations_follow_the_numbers():
    """reproduce_paper's sentences are chosen by conditions on the numbers they cite."""
    spec = importlib.util.spec_from_file_location(
        "reproduce_paper", os.path.join(ROOT, "scripts", "reproduce_paper.py")
    )
    rep = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(rep)
    from jaxuw.config import Config

    class Sim:  # the paper-GA simulation's result
        metrics = {"max_abs_e1_window": [5e-5, 1e-5]}
        fitness = 0.003

    def lines(fdis, grav, e1=(2e-8, 5e-9), tau=(36.0, 12.0), ga_fit=0.002, man_fit=0.005):
        e1 = np.array(e1)
        pd = {"max_abs_e1_window": [0.47, 0.14]}
        return rep.explanations(
            Config(),
            e1,
            e1 / np.array(rep.PAPER["e1"]),
            Sim(),
            np.array(pd["max_abs_e1_window"]) / e1,
            pd,
            np.array(tau),
            {"fitness": ga_fit, "tau_peak": [596.0, 31.0]},
            {"fitness": man_fit},
            np.array(fdis),
            np.array(grav),
            np.array([1.5, 0.0]),
        )

    text = " ".join(lines(fdis=(35.0, 11.6), grav=(7.6, 1.3)))
    assert "The drag dominates them" in text and "Gravity dominates" not in text
    assert "paper's own GA gains also track better" in text and "start-up" in text
    text = " ".join(lines(fdis=(2.0, 0.5), grav=(7.6, 1.3), tau=(8.0, 1.6)))
    assert "Gravity dominates them" in text and "within 25 % of the gravity torque" in text
    text = " ".join(lines(fdis=(2.0, 0.5), grav=(7.6, 1.3), tau=(7.0, 1.4)))
    assert "dominates" not in text  # within the paper's bounds: no explanation needed
    assert "not better" in " ".join(lines(fdis=(35.0, 11.6), grav=(7.6, 1.3), ga_fit=0.01))

"""The objective terms of the evaluation window (docs/MODEL.md §8), against a hand computation in NumPy
from every sample of a trace, on both clocks; the ``[fitness] terms`` objective; its configuration."""

import json

import numpy as np
import pytest

import jaxuw
from jaxuw.config import ConfigError, from_dict, to_dict
from jaxuw.config.params import TERMS
from jaxuw.config.text import load_toml
from jaxuw.report.compare import compare
from tests.conftest import SMALL_ARGS, SMALL_CONFIG, cli


def hand_terms(tr, t_w, eval_window, dt, applied, tau_max=None):
    """Every term from the recorded samples (every sample recorded): tracking over the window's samples
    with weight ``dt``, effort over the window's applied torques (``applied``: a mask over the samples),
    Σ|τ_k − τ_{k−1}| with τ_{−1} = 0."""
    t, e1, tau, ft = tr["t"], tr["e1"], tr["tau"], tr["ftilde"]
    win = t >= t_w - 1e-12
    eff = win & applied
    prev = np.vstack([np.zeros((1, tau.shape[1])), tau[:-1]])
    out = {
        "e1_max": np.abs(e1[win]).max(axis=0),
        "e1_iae": (np.abs(e1[win]) * dt).sum(axis=0),
        "e1_ise": (e1[win] ** 2 * dt).sum(axis=0),
        "e1_itae": ((t[win, None] - t_w) * np.abs(e1[win]) * dt).sum(axis=0),
        "tau_rms": np.sqrt((tau[eff] ** 2).mean(axis=0)),
        "tau_variation": np.abs(tau - prev)[eff].sum(axis=0) / eval_window,
        "saturation": np.zeros(tau.shape[1]),
        "do_error": np.abs(ft[win]).max(axis=0),
    }
    if tau_max is not None:
        out["saturation"] = (np.abs(tau[eff]) >= np.asarray(tau_max) * (1 - 1e-12)).mean(axis=0)
    return out


@pytest.mark.parametrize("clock", ["continuous", "sampled"])
def test_every_term_equals_a_hand_computation_from_every_sample(clock):
    data = {**SMALL_CONFIG, "sim": {**SMALL_CONFIG["sim"], "record_every": 1}}
    if clock == "sampled":  # 1 kHz with limits that bind, every sample recorded (record_every · dt = T_s)
        data = {
            **data,
            "controller": {"rate_hz": 1000.0},
            "actuators": {"tau_max": [15.0, 4.0]},
            "sim": {**data["sim"], "record_every": 2},
        }
    cfg = from_dict(data)
    res = jaxuw.simulate("paper-ga", config=cfg, trace=True)
    tr, got = res.trace, res.metrics["objectives"]
    assert set(got) == set(TERMS)
    n = len(tr["t"])
    if clock == "continuous":
        assert n == round(cfg.task.duration / cfg.sim.dt) + 1  # every step and the final sample
        applied, dt, tau_max = np.ones(n, bool), cfg.sim.dt, None
    else:
        assert n == round(cfg.task.duration * 1000) + 1
        applied = np.arange(n) < n - 1  # the final command is never applied
        dt, tau_max = 1e-3, cfg.controller.actuators.tau_max
    want = hand_terms(
        tr, cfg.task.duration - cfg.task.eval_window, cfg.task.eval_window, dt, applied, tau_max
    )
    for term in TERMS:
        np.testing.assert_allclose(got[term], want[term], rtol=1e-9, atol=1e-15, err_msg=term)
    if clock == "sampled":
        assert 0 < max(got["saturation"]) < 1  # the limits bind on part of the window
    np.testing.assert_array_equal(got["e1_max"], res.metrics["max_abs_e1_window"])
    np.testing.assert_array_equal(got["do_error"], res.metrics["max_abs_do_error_window"])


def test_a_weighted_objective_is_the_weighted_sum_of_its_terms_in_every_path():
    """``[fitness] terms``: the fitness of simulate and of a population call is
    Σ weight · term over the joints (per-joint weights broadcast); eq. 40 is the default."""
    weights = {"e1_itae": 1.0, "tau_variation": [1e-4, 3e-4], "e1_max": [0.0, 2.0]}
    cfg = from_dict({**SMALL_CONFIG, "fitness": {"terms": weights}})
    r = jaxuw.simulate("paper-ga", config=cfg)
    o = r.metrics["objectives"]
    want = (
        sum(o["e1_itae"]) + 1e-4 * o["tau_variation"][0] + 3e-4 * o["tau_variation"][1] + 2 * o["e1_max"][1]
    )
    assert r.metrics["fitness"] == pytest.approx(want, rel=1e-12)
    assert jaxuw.simulate("paper-ga", config=cfg, trace=True).metrics["fitness"] == pytest.approx(
        want, rel=1e-12
    )
    batch = jaxuw.evaluate(jaxuw.stack_gains([jaxuw.PAPER_GA, jaxuw.PAPER_MANUAL]), config=cfg)
    assert batch["fitness"][0] == pytest.approx(want, rel=1e-12)
    default = from_dict(SMALL_CONFIG)
    d = jaxuw.simulate("paper-ga", config=default).metrics
    e1, ft = d["max_abs_e1_window"], d["max_abs_do_error_window"]
    assert d["fitness"] == pytest.approx(e1[0] + 2 * e1[1] + ft[0] + ft[1], rel=1e-14)  # eq. 40
    as_terms = from_dict({**SMALL_CONFIG, "fitness": {"terms": {"e1_max": [1.0, 2.0], "do_error": 1.0}}})
    assert (
        jaxuw.simulate("paper-ga", config=as_terms).metrics["fitness"] == d["fitness"]
    )  # eq. 40, bit for bit
    assert to_dict(cfg)["fitness"]["terms"] == {
        k: v if isinstance(v, list) else [v] for k, v in weights.items()
    }
    assert from_dict(to_dict(cfg)) == cfg


@pytest.mark.parametrize(
    "terms,message",
    [
        ({"e1_iea": 1.0}, "unknown key 'fitness.terms.e1_iea' (allowed: e1_max, "),
        ({"e1_iae": -1.0}, "fitness.terms.e1_iae: every weight must be finite and >= 0 (got [-1.0])"),
        ({"e1_iae": [1.0, 2.0, 3.0]}, "fitness.terms.e1_iae: must be one weight or 2, one per joint (got 3)"),
        ({"e1_iae": 0.0}, "fitness.terms: at least one weight must be > 0"),
        ({"e1_iae": "high"}, "fitness.terms.e1_iae: must be a number or a list of numbers"),
        ("e1_iae", "fitness.terms: must be a table of TERM = weight"),
    ],
)
def test_a_bad_objective_is_one_line_naming_the_field(terms, message):
    with pytest.raises(ConfigError) as err:
        from_dict({"fitness": {"terms": terms}})
    assert message in str(err.value) and "\n" not in str(err.value)


def test_the_effort_weight_is_not_added_to_a_weighted_objective():
    with pytest.raises(ConfigError, match="^fitness.effort_weight: adds to eq. 40 only; with fitness.terms"):
        from_dict({"fitness": {"terms": {"e1_iae": 1.0}, "effort_weight": 0.1}})


@pytest.mark.slow
def test_the_cli_tunes_on_a_weighted_objective_and_reports_every_term(tmp_path):
    """A tune on ``fitness.terms`` (set from the command line) reports every term in best.json, its
    fitness the weighted term; compare's table has a column per term."""
    out = tmp_path / "run"
    r = cli(["tune", *SMALL_ARGS, "--set", "fitness.terms.e1_iae=1.0", "--out", str(out)])
    assert r.returncode == 0, r.stderr
    best = json.loads((out / "best.json").read_text())
    assert set(best["metrics"]["objectives"]) == set(TERMS)
    assert best["fitness"] == pytest.approx(sum(best["metrics"]["objectives"]["e1_iae"]), rel=1e-12)
    cfg = from_dict(load_toml(str(out / "config.toml")))
    assert cfg.task.terms == (("e1_iae", (1.0,)),)  # the run's config.toml keeps the objective
    rows = compare(
        cfg, ga_gains=jaxuw.Gains.from_dict(best["gains"]), out=str(tmp_path / "cmp"), figures=False
    )
    assert all(set(row["objectives"]) == set(TERMS) for row in rows["rows"])
    md = (tmp_path / "cmp" / "comparison.md").read_text()
    assert "| controller | `e1_max` | `e1_iae` |" in md and "`do_error`" in md


def test_the_gradient_method_refuses_a_weighted_objective(tmp_path):
    r = cli(
        [
            "tune",
            "--method",
            "gradient",
            *SMALL_ARGS,
            "--set",
            "fitness.terms.e1_iae=1.0",
            "--out",
            str(tmp_path / "g"),
        ]
    )
    assert r.returncode == 2 and "fitness.terms: the gradient method descends a smooth surrogate" in r.stderr
    assert not (tmp_path / "g").exists()


def test_simulate_prints_every_term_and_names_the_objective():
    from tests.conftest import SIM_ARGS

    r = cli(["simulate", *SIM_ARGS])
    assert r.returncode == 0, r.stderr
    for line in (
        "e1_iae (rad s)",
        "e1_itae (rad s^2)",
        "tau_variation (N m/s)",
        "at the limit (% of samples)",
    ):
        assert line in r.stdout, r.stdout
    assert "fitness (eq. 40)" in r.stdout
    r = cli(["simulate", *SIM_ARGS, "--set", "fitness.terms={e1_iae = 1.0, tau_rms = [0.0, 1e-3]}"])
    assert r.returncode == 0 and "fitness (terms: e1_iae, tau_rms)" in r.stdout, r.stdout + r.stderr


def test_a_robust_evaluation_reports_each_terms_worst_over_the_scenarios():
    """With a scenario set, each objective term of a candidate is its worst over the scenarios, as the
    two maxima are (so a robust tune's best.json holds them too)."""
    from jaxuw.sim import scenarios as S
    from jaxuw.sim.evaluator import PopulationEvaluator

    cfg = from_dict({**SMALL_CONFIG, "fitness": {"terms": {"e1_iae": 1.0}}})
    sc = S.from_spec({"include_nominal": True, "scenario": [{"name": "fast", "current": {"base": 1.2}}]}, cfg)
    gains = jaxuw.stack_gains([jaxuw.PAPER_GA, jaxuw.PAPER_MANUAL])
    out = PopulationEvaluator(cfg, 2, scenarios=sc)(gains)
    each = [
        jaxuw.simulate(g, config=cfg.replace(plant=p, task=t)).metrics["objectives"]
        for g in (jaxuw.PAPER_GA, jaxuw.PAPER_MANUAL)
        for p, t in zip(sc.plants, sc.tasks)
    ]
    for i in range(2):
        for term in ("e1_iae", "e1_itae", "tau_variation"):
            worst = np.max([each[2 * i + s][term] for s in range(2)], axis=0)
            np.testing.assert_allclose(out[term][i], worst, rtol=1e-9, err_msg=term)

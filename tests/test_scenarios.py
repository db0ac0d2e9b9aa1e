"""Scenario ensembles: the file format, the aggregate, population × scenarios in one call, robust tune."""

import dataclasses
import json
import os

import jax
import numpy as np
import pytest

import jaxuw
from jaxuw.config import ConfigError, from_dict
from jaxuw.opt import ga as GA
from jaxuw.opt.tune import tune
from jaxuw.sim import scenarios as S
from jaxuw.sim.evaluator import PopulationEvaluator
from tests.conftest import ROOT, SIM_ARGS, SMALL_ARGS, SMALL_CONFIG, cli, small_config

SPEC = {
    "include_nominal": True,
    "sample": {
        "count": 3,
        "seed": 7,
        "current": {"base": [0.2, 1.0], "direction": [-0.5, 0.5], "step_time": [0.1, 0.4]},
        "plant": {"m_dry": [-0.2, 0.2], "cd": [-0.3, 0.3], "ca": [-0.3, 0.3], "rho": [-0.03, 0.03]},
        "task": {"amplitude": [-0.2, 0.2], "frequency": [-0.2, 0.2]},
    },
    "scenario": [
        {
            "name": "cross",
            "current": {"base": 1.2, "direction": 1.5708},
            "plant": {"cd": 0.5},
            "task": {"amplitude": -0.1},
        }
    ],
}


def test_scenario_file_builds_the_documented_set():
    cfg = small_config()
    sc = S.from_spec(SPEC, cfg)
    assert sc.size == 5 and sc.names[0] == "nominal" and sc.names[-1] == "cross"
    assert sc.plants[0] == cfg.plant and sc.tasks[0] == cfg.task
    cross_p, cross_t = sc.plants[-1], sc.tasks[-1]
    assert cross_p.current.base == 1.2 and cross_p.current.direction == 1.5708  # absolute
    assert cross_p.cd == pytest.approx(cfg.plant.cd * 1.5)  # relative
    assert cross_p.current.step == cfg.plant.current.step  # untouched fields stay
    np.testing.assert_allclose(cross_t.amplitude, np.array(cfg.task.amplitude) * 0.9)
    for p, t, v in zip(sc.plants[1:4], sc.tasks[1:4], sc.values[1:4]):
        assert 0.2 <= p.current.base <= 1.0
        np.testing.assert_allclose(p.m_dry, np.array(cfg.plant.m_dry) * (1 + v["plant.m_dry"]))
        np.testing.assert_allclose(t.frequency, np.array(cfg.task.frequency) * (1 + v["task.frequency"]))
    # a seed fixes the set; another seed gives another one
    assert S.from_spec(SPEC, cfg).values == sc.values
    other = json.loads(json.dumps(SPEC))
    other["sample"]["seed"] = 8
    assert S.from_spec(other, cfg).values != sc.values


@pytest.mark.parametrize(
    "spec, msg",
    [
        ({"sample": {"count": 0}}, "sample.count"),
        ({"sample": {"count": 2, "plant": {"length": [0, 1]}}}, "sample.plant.length"),
        ({"sample": {"count": 2, "current": {"base": [1.0, 0.5]}}}, "sample.current.base"),
        ({"scenario": [{"plant": {"cd": -1.0}}]}, "plant.cd"),
        ({"scenario": [{"wind": {}}]}, "wind"),
        ({"aggregate": "median"}, "aggregate"),
        ({"colour": 1}, "colour"),
        ({}, "no scenarios"),
    ],
)
def test_bad_scenario_files_name_the_field(spec, msg):
    with pytest.raises(ConfigError, match=msg):
        S.from_spec(spec, small_config())


def test_aggregate_worst_mean_quantile_and_divergence():
    fit = np.array([[1.0, 2.0, 3.0, 4.0], [1.0, 2.0, np.nan, 4.0], [1.0, 1.0, 1.0, 1.0]])
    div = np.array([[False] * 4, [False, False, True, False], [False, False, False, True]])
    np.testing.assert_array_equal(S.aggregate(fit, div, "worst"), [4.0, np.inf, np.inf])
    np.testing.assert_array_equal(S.aggregate(fit[:1], div[:1], "mean"), [2.5])
    np.testing.assert_allclose(S.aggregate(fit[:1], div[:1], "q50"), [2.5])
    np.testing.assert_allclose(S.aggregate(fit[:1], div[:1], "q90"), [np.quantile([1, 2, 3, 4], 0.9)])
    for bad in ("q101", "max", "q"):
        with pytest.raises(ConfigError):
            S.check_aggregate(bad)


@pytest.mark.slow
def test_population_times_scenarios_equals_one_simulation_each(rng):
    cfg = small_config()
    sc = S.from_spec(SPEC, cfg).with_aggregate("mean")
    # a population's worth of chromosomes: the program of the robust tune below (the aggregate is applied
    # on the host, after the call)
    chroms = GA.random_valid(rng, cfg.ga.population, 9)
    res = PopulationEvaluator(cfg, cfg.ga.population, scenarios=sc)(
        GA.chromosomes_to_gains(chroms, cfg.ga, 2)
    )
    assert res["scenario_fitness"].shape == (cfg.ga.population, sc.size)
    gains = GA.genes_to_gains(GA.decode(chroms, 9), cfg.ga)
    singles = [jaxuw.evaluate(gains, cfg.replace(plant=p, task=t)) for p, t in zip(sc.plants, sc.tasks)]
    for j, single in enumerate(singles):
        # vmap over scenarios is another XLA program: equal to ~1e-8, not bitwise
        np.testing.assert_allclose(res["scenario_fitness"][:, j], single["fitness"], rtol=1e-6)
    np.testing.assert_allclose(res["fitness"], res["scenario_fitness"].mean(axis=1))
    np.testing.assert_allclose(
        res["max_abs_e1"], np.max([s["max_abs_e1"] for s in singles], axis=0), rtol=1e-6
    )
    assert len({float(v) for v in res["scenario_fitness"][0]}) == sc.size  # the scenarios really differ


@pytest.mark.slow
def test_divergence_in_one_scenario_is_divergence_of_the_chromosome(rng):
    cfg = small_config()
    # a 2000 m/s current blows any controller up: that scenario diverges, the nominal one does not
    sc = S.from_spec({"include_nominal": True, "scenario": [{"current": {"base": 2000.0}}]}, cfg)
    res = PopulationEvaluator(cfg, 2, scenarios=sc)(
        GA.chromosomes_to_gains(GA.random_valid(rng, 2, 9), cfg.ga, 2)
    )
    assert not res["scenario_diverged"][:, 0].any() and res["scenario_diverged"][:, 1].all()
    assert res["diverged"].all() and np.isinf(res["fitness"]).all()


@pytest.mark.slow
def test_robust_tune_resumes_like_an_uninterrupted_run(tmp_path):
    cfg = small_config()
    sc = S.from_spec(SPEC, cfg)
    full = tune(cfg, scenarios=sc)
    part = tune(cfg, scenarios=sc, out=str(tmp_path / "r"), stop_after=2)
    rest = tune(cfg, scenarios=sc, out=str(tmp_path / "r"), resume=True)
    assert not part.complete and rest.complete
    assert np.array_equal(rest.populations, full.populations) and np.array_equal(
        rest.fitnesses, full.fitnesses
    )
    best = json.load(open(tmp_path / "r" / "best.json"))
    assert best["scenarios"]["count"] == 5 and best["scenarios"]["aggregate"] == "worst"
    assert best["fitness"] == max(best["scenarios"]["fitness"])
    with pytest.raises(ConfigError, match="scenario set"):
        tune(cfg, scenarios=sc.with_aggregate("mean"), out=str(tmp_path / "r"), resume=True)
    with pytest.raises(ConfigError, match="scenario set"):
        tune(cfg, out=str(tmp_path / "r"), resume=True)
    assert len(set(best["scenarios"]["fitness"])) == sc.size  # the set really is used
    with pytest.raises(ConfigError, match="stop-after"):
        tune(cfg, stop_after=0)


@pytest.mark.slow
def test_cli_robust_tune_and_held_out_compare(tmp_path):
    train = os.path.join(ROOT, "examples", "scenarios", "train.toml")
    held = os.path.join(ROOT, "examples", "scenarios", "heldout.toml")
    args = [*SMALL_ARGS, "--generations", "2"]
    run = tmp_path / "robust"
    r = cli(
        ["tune", *args, "--scenarios", train, "--aggregate", "q90", "--out", str(run), "--stop-after", "1"]
    )
    assert r.returncode == 0, r.stderr
    assert "q90 over 16 scenarios" in r.stdout and (run / "scenarios.toml").exists()
    # resuming needs no --scenarios: the run keeps its own set and aggregate
    r = cli(["tune", "--resume", str(run), "--no-progress"])
    assert r.returncode == 0, r.stderr
    r = cli(["tune", "--resume", str(run), "--aggregate", "worst", "--no-progress"])
    assert r.returncode == 2 and "scenario set" in r.stderr
    out = tmp_path / "cmp"
    r = cli(
        ["compare", "--scenarios", held, "--gains-file", str(run / "best.json"), *SIM_ARGS, "--out", str(out)]
    )
    assert r.returncode == 0, r.stderr
    data = json.load(open(out / "scenarios.json"))
    assert [row["controller"] for row in data["rows"]] == ["paper-GA", "paper-manual", "robust"]
    assert all(len(row["fitness"]) == 32 for row in data["rows"])
    assert (out / "scenarios_fitness.png").exists() and "| robust |" in (out / "scenarios.md").read_text()


def test_cli_bad_scenario_file_is_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[sample]\ncount = 4\n[sample.current]\nspeed = [0, 1]\n")
    r = cli(["tune", "--scenarios", str(bad), "--out", str(tmp_path / "run")], cwd=tmp_path)
    assert (
        r.returncode == 2 and "sample.current.speed" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    )
    assert not (tmp_path / "run").exists()
    r = cli(["tune", "--aggregate", "worst", "--out", str(tmp_path / "run")], cwd=tmp_path)
    assert r.returncode == 2 and "--aggregate" in r.stderr
    r = cli(["compare", "--gains-file", "a.json", "--gains-file", "b.json"], cwd=tmp_path)
    assert r.returncode == 2 and "--gains-file" in r.stderr


@pytest.mark.slow
def test_scenario_set_carries_strip_drag_and_dataclass_equality():
    cfg = from_dict({**SMALL_CONFIG, "plant": {"drag_model": "strip", "strip_points": 4}})
    sc = S.from_spec({"sample": {"count": 2, "plant": {"cd": [-0.1, 0.1]}}}, cfg)
    assert all(p.drag_model == "strip" and p.strip_points == 4 for p in sc.plants)
    chrom = GA.random_valid(np.random.default_rng(0), 2, 9)
    res = PopulationEvaluator(cfg, 2, scenarios=sc)(GA.chromosomes_to_gains(chrom, cfg.ga, 2))
    gains = GA.genes_to_gains(GA.decode(chrom, cfg.ga.bits), cfg.ga)
    for i in range(2):  # each (chromosome, scenario) is that plant's strip-drag simulation
        g = jax.tree_util.tree_map(lambda a: a[i], gains)
        for j, plant in enumerate(sc.plants):
            direct = jaxuw.simulate(g, config=cfg.replace(plant=plant)).fitness
            assert res["scenario_fitness"][i, j] == pytest.approx(direct, rel=1e-9)
    lumped = jaxuw.simulate(
        jax.tree_util.tree_map(lambda a: a[0], gains),
        config=cfg.replace(plant=dataclasses.replace(sc.plants[0], drag_model="lumped")),
    ).fitness
    assert res["scenario_fitness"][0, 0] != pytest.approx(lumped, rel=1e-3)


def test_run_directory_copy_of_a_set_rebuilds_the_same_set():
    import tomllib

    cfg = small_config()
    sc = S.from_spec(SPEC, cfg).with_aggregate("q75")  # built in Python: no source text
    again = S.from_spec(tomllib.loads(sc.to_toml()), cfg)
    assert again.fingerprint() == sc.fingerprint() and again.aggregate == "q75"
    assert again.values == sc.values and again.names == sc.names

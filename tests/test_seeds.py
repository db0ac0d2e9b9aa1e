"""``jaxuw tune --seeds N``: lock-step GA runs equal single-seed runs, files, resume, errors."""

import csv
import dataclasses
import json
import os

import numpy as np
import pytest

import jaxuw
from jaxuw.config import ConfigError, from_dict
from jaxuw.opt import seeds as S
from jaxuw.opt.tune import tune
from jaxuw.report.seeds_figure import write_seeds_figure
from tests.conftest import SMALL_ARGS, SMALL_CONFIG, cli

pytestmark = pytest.mark.slow  # lock-step GA runs of several seeds

#: the suite's canonical problem with seed 3: seeds 3 and 4 run in lock-step
TINY_ARGS = [*SMALL_ARGS, "--seed", "3"]
G = SMALL_CONFIG["ga"]["generations"]


def tiny(**sim):
    return from_dict(
        {**SMALL_CONFIG, "sim": {**SMALL_CONFIG["sim"], **sim}, "ga": {**SMALL_CONFIG["ga"], "seed": 3}}
    )


@pytest.fixture(scope="module")
def lockstep(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("seeds") / "run")
    res = S.tune_seeds(tiny(), 2, out=out)
    write_seeds_figure(res)  # what `jaxuw tune --seeds` does after the run
    return res


def test_each_seed_equals_its_single_seed_run_in_one_call_per_generation(lockstep):
    assert lockstep.lockstep and lockstep.seeds == [3, 4]
    assert lockstep.n_calls == G  # every seed's new chromosomes in one evaluator call per generation
    cfg = tiny()
    for seed, res in zip(lockstep.seeds, lockstep.results):
        one = tune(cfg.replace(ga=dataclasses.replace(cfg.ga, seed=seed)))
        assert np.array_equal(one.populations, res.populations), seed
        assert np.array_equal(one.fitnesses, res.fitnesses), seed  # bit for bit
        assert one.best_chromosome == res.best_chromosome
    assert lockstep.n_evaluations == sum(r.n_evaluations for r in lockstep.results)


def test_run_directory_files(lockstep):
    out = lockstep.out
    assert json.load(open(os.path.join(out, "seeds.json"))) == {"seeds": [3, 4]}
    for f in ("config.toml", "seeds.csv", "seeds.png", "seeds.pdf", "timing.json"):
        assert os.path.exists(os.path.join(out, f)), f
    rows = list(csv.DictReader(open(os.path.join(out, "seeds.csv"))))
    assert tuple(rows[0]) == S.SUMMARY_COLUMNS and [int(r["seed"]) for r in rows] == [3, 4]
    for r in rows:
        d = S.seed_dir(out, int(r["seed"]))
        assert sorted(os.listdir(d)) == [
            "best.json",
            "checkpoint.npz",
            "checkpoint.prev.npz",
            "config.toml",
            "history.csv",
            "manifest.json",
            "population.npz",
            "timing.json",
        ]
        best = json.load(open(os.path.join(d, "best.json")))
        assert float(r["best_fitness"]) == best["fitness"] and r["chromosome"] == best["chromosome"]
        assert int(r["best_generation"]) == best["generation"] and int(r["generations_done"]) == G
        assert float(r["K1"]) == best["gains"]["K1"] and float(r["gamma2"]) == best["gains"]["gamma2"]
        assert "seed = {}".format(r["seed"]) in open(os.path.join(d, "config.toml")).read()
    timing = json.load(open(os.path.join(out, "timing.json")))
    assert timing["seeds"] == 2 and timing["calls"] == G and timing["lockstep"] is True


def test_resume_continues_every_seed_and_equals_the_uninterrupted_run(lockstep, tmp_path):
    out = str(tmp_path / "run")
    part = S.tune_seeds(tiny(), 2, out=out, stop_after=2)
    assert not part.complete and all(len(r.populations) == 2 for r in part.results)
    calls = []
    rest = S.tune_seeds(tiny(), 2, out=out, resume=True, callback=calls.append)
    assert rest.complete and rest.n_calls == G - 2
    # the callback: each lock-step generation's GenerationReport per seed, as tune gives one
    assert [[r.generation for r in reports] for reports in calls] == [[g, g] for g in range(2, G)]
    for reports in calls:
        for r, res in zip(reports, rest.results):
            row = res.history[r.generation]
            assert isinstance(r, jaxuw.GenerationReport) and r.best_fitness == row["best"]
            np.testing.assert_array_equal(r.fitness, res.fitnesses[r.generation])
    for a, b in zip(rest.results, lockstep.results):
        assert np.array_equal(a.populations, b.populations) and np.array_equal(a.fitnesses, b.fitnesses)
    assert open(os.path.join(out, "seeds.csv")).read() == open(os.path.join(lockstep.out, "seeds.csv")).read()


def test_a_seed_directory_is_an_ordinary_resumable_run(tmp_path):
    out = str(tmp_path / "run")
    S.tune_seeds(tiny(), 2, out=out, stop_after=1)
    cfg = tiny()
    alone = tune(cfg.replace(ga=dataclasses.replace(cfg.ga, seed=4)), out=S.seed_dir(out, 4), resume=True)
    single = tune(cfg.replace(ga=dataclasses.replace(cfg.ga, seed=4)))
    assert np.array_equal(alone.populations, single.populations)
    assert np.array_equal(alone.fitnesses, single.fitnesses)


def test_generic_step_runs_one_call_per_seed_and_still_equals_single_runs():
    cfg = tiny(kernel="generic")
    res = S.tune_seeds(cfg, 2)
    assert not res.lockstep  # one call per seed (and generation with new chromosomes)
    assert res.n_calls == sum(1 for r in res.results for h in r.history if h["n_evaluated"])
    one = tune(cfg.replace(ga=dataclasses.replace(cfg.ga, seed=4)))
    assert np.array_equal(one.fitnesses, res.results[1].fitnesses)


def test_bad_seed_counts_and_mismatched_resume_are_one_line_errors(lockstep, tmp_path):
    for bad in (0, -1, 1001, 2.5, True):
        with pytest.raises(ConfigError, match=r"--seeds: must be an integer in \[1, 1000\]"):
            S.tune_seeds(tiny(), bad)
    with pytest.raises(ConfigError, match="has seeds 3…4 \\(2\\); got 3…5 \\(3\\)"):
        S.tune_seeds(tiny(), 3, out=lockstep.out, resume=True)
    with pytest.raises(ConfigError, match="no multi-seed run"):
        S.tune_seeds(tiny(), 2, out=str(tmp_path), resume=True)
    with pytest.raises(ConfigError, match="not empty"):
        S.tune_seeds(tiny(), 2, out=lockstep.out)


def test_cli_seeds_and_resume(tmp_path):
    out = str(tmp_path / "run")
    r = cli(["tune", *TINY_ARGS, "--seeds", "2", "--out", out, "--stop-after", "2"])
    assert r.returncode == 0, r.stderr
    assert (
        "seed  best fitness" in r.stdout and "in 2 calls (one call per generation for all seeds)" in r.stdout
    )
    assert f"continue with: jaxuw tune --resume {out}" in r.stdout
    r = cli(["tune", "--resume", out, "--no-progress"])  # the seeds are found in seeds.json
    assert r.returncode == 0, r.stderr
    assert "best fitness over 2 seeds" in r.stdout
    for args, msg in (
        (["--seeds", "0"], "--seeds: must be an integer in [1, 1000]"),
        (["--seeds", "2", "--method", "random"], "--seeds: runs the ga method only"),
        (["--resume", out, "--seeds", "3"], "--seeds: the run in"),
    ):
        bad = cli(
            ["tune", *TINY_ARGS, *args, *([] if "--resume" in args else ["--out", str(tmp_path / "x")])]
        )
        assert bad.returncode == 2 and msg in bad.stderr and "Traceback" not in bad.stderr, bad.stderr
    assert not os.path.exists(tmp_path / "x")
    r = cli(["plot", out])
    assert r.returncode == 2 and "is a multi-seed run" in r.stderr and "seed-K" in r.stderr, r.stderr


def test_three_link_seeds_summary_has_every_gain(tmp_path):
    """seeds.csv and the terminal table carry one γ per link (columns follow the arm)."""
    from jaxuw.config.text import load_toml
    from tests.conftest import ROOT

    base = from_dict(load_toml(os.path.join(ROOT, "examples", "three_link.toml")))
    cfg = from_dict(
        {
            "task": {"duration": 0.3, "eval_window": 0.2},
            "sim": {"dt": 5e-4, "policy": "uniform"},
            "ga": {"population": 4, "generations": 1},
            "evaluator": {"adaptive_batch": False},
        },
        base=base,
    )
    res = S.tune_seeds(cfg, 2, out=str(tmp_path / "run"))
    rows = list(csv.DictReader(open(tmp_path / "run" / "seeds.csv")))
    assert tuple(rows[0]) == S.summary_columns(3) and "gamma3" in rows[0]
    for r, one in zip(rows, res.results):
        assert float(r["gamma3"]) == float(one.best_gains.gamma[2])
    assert "gamma3" in S.report(res).splitlines()[0]

"""`jaxuw tune` and `jaxuw.tune`: one compile, elitism, determinism, failures, checkpoint/resume."""

import csv
import dataclasses
import json
import os
import signal

import jax
import numpy as np
import pytest

import jaxuw
from jaxuw.config import checks as config_checks
from jaxuw.config import from_dict
from jaxuw.opt.tune import tune
from tests.conftest import SMALL_ARGS, cli, copy_run, signal_mid_run, small_config

#: the canonical small problem (tests/conftest.py), under the names other test modules import
small = small_config

#: the configuration the stored run below was made with: the canonical task and GA with the adaptive
#: batch sizes (the evaluator's default), so the batch-size tests see several programs
STORED = {
    "task": {"duration": 1.0, "eval_window": 0.5},
    "sim": {"dt": 5e-4, "policy": "uniform"},
    "ga": {"population": 6, "generations": 5},
}


def stored(**ga):
    d = json.loads(json.dumps(STORED))
    d["ga"].update(ga)
    return from_dict(d)


@pytest.fixture(scope="module")
def run_a():
    return tune(stored(seed=3))


@pytest.mark.slow  # GA runs
def test_fixed_batch_is_one_compilation_and_agrees_with_adaptive(run_a):
    cfg = stored(seed=3)
    fixed = tune(cfg.replace(evaluator=dataclasses.replace(cfg.evaluator, adaptive_batch=False)))
    assert fixed.n_traces + fixed.n_loaded == 1  # built here, or taken from the program cache
    assert np.array_equal(fixed.populations, run_a.populations)
    np.testing.assert_allclose(fixed.fitnesses, run_a.fitnesses, rtol=1e-6)


@pytest.mark.slow
def test_one_compilation_per_batch_size_elite_not_resimulated_best_never_worse(run_a):
    h = run_a.history
    # one compilation per batch size, all up front (the GA's evaluator precompiles them side by side):
    # on CPU devices ("split") devices × 2, 3, 4 up to the P − 1 = 5 new chromosomes a generation
    # can have (per device, at least 2); each generation runs on the calls of call_plan
    n_dev = len(jax.local_devices())
    per_device = max(2, -(-5 // n_dev))
    allowed = [n_dev * p for p in (2, 3, 4) if p <= per_device]
    assert run_a.n_traces + run_a.n_loaded == len(allowed), (run_a.n_traces, run_a.n_loaded, allowed)
    assert len(h) == 5 and h[0]["n_evaluated"] == 6
    assert all(r["n_evaluated"] <= 5 for r in h[1:])  # the elite comes from the cache
    best = [r["best"] for r in h]
    assert all(b1 <= b0 for b0, b1 in zip(best, best[1:]))
    assert run_a.best_fitness == best[-1] == run_a.fitnesses.min()
    # elitism: the best-so-far chromosome is member 0 of every later generation
    for g in range(1, 5):
        assert run_a.fitnesses[g, 0] == min(run_a.fitnesses[:g].min(), run_a.fitnesses[g - 1].min())
    assert run_a.n_evaluations == sum(r["n_evaluated"] for r in h)


@pytest.mark.slow
def test_default_run_is_bit_identical_to_the_stored_run(run_a):
    """The paper's chromosome is unchanged by per-gain ranges (ga.genes empty): this run (STORED, seed 3)
    was stored before they existed."""
    import hashlib

    assert run_a.best_chromosome == "011000100001111001111010111111000100000011000000100111010010100"
    assert hashlib.sha256(np.ascontiguousarray(run_a.populations).tobytes()).hexdigest() == (
        "6cf41bcae4fa8d924f6be1e8d7ac77e704c033676fbd456d0e5dd689c412edf3"
    )
    # the GA's decisions are bit-identical; the fitness value itself may move in the 10th digit with
    # the simulator's rounding (a change of an elementary function's form, say), hence 1e-8
    assert run_a.best_fitness == pytest.approx(0.00039469137164616086, rel=1e-8)


@pytest.mark.slow
def test_same_seed_same_run_different_seed_different_run(run_a):
    again = tune(stored(seed=3))
    assert np.array_equal(again.populations, run_a.populations)
    assert np.array_equal(again.fitnesses, run_a.fitnesses)
    other = tune(stored(seed=4))
    assert not np.array_equal(other.populations, run_a.populations)


@pytest.mark.slow
def test_best_matches_a_direct_simulation(run_a):
    r = jaxuw.simulate(run_a.best_gains, config=run_a.config)
    assert r.fitness == pytest.approx(run_a.best_fitness, rel=1e-6)


@pytest.mark.slow
def test_diverging_chromosomes_are_data_not_crashes():
    # dt = 4 ms: most random chromosomes blow up numerically (docs/MODEL.md §4)
    res = tune(
        from_dict(
            {
                "task": {"duration": 1.0, "eval_window": 0.5},
                "sim": {"dt": 0.004, "policy": "uniform"},
                "ga": {"population": 8, "generations": 3, "seed": 1},
                "evaluator": {"adaptive_batch": False},  # one program: batch sizes are tested below
            }
        )
    )
    n_div = sum(r["n_diverged"] for r in res.history)
    assert n_div > 0
    assert np.isfinite(res.best_fitness) and not res.best_metrics["diverged"]
    assert np.isinf(res.fitnesses).sum() == n_div


@pytest.mark.slow
def test_callback_per_generation():
    seen = []
    tune(
        small(generations=3),
        callback=lambda rep: seen.append((rep.generation, rep.best_fitness, rep.n_evaluated)),
    )
    assert [s[0] for s in seen] == [0, 1, 2]


def read_history(path):
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        r.pop("wall_s")  # wall time is the one column that differs between two identical runs
    return rows


@pytest.mark.slow  # a GA run
def test_cli_run_directory(tmp_path, shared_runs, monkeypatch):
    out = shared_runs.finished  # jaxuw tune SMALL_ARGS --out DIR
    names = set(os.listdir(out))
    assert {
        "config.toml",
        "best.json",
        "history.csv",
        "population.npz",
        "checkpoint.npz",
        "timing.json",
    } <= names
    best = json.loads(open(os.path.join(out, "best.json")).read())
    assert set(best["gains"]) == set(jaxuw.GAIN_NAMES) and len(best["chromosome"]) == 63
    assert set(best) >= {"gains", "fitness", "chromosome", "generation", "metrics"}
    with open(os.path.join(out, "history.csv")) as fh:
        header = next(csv.reader(fh))
    assert header == ["generation", "best", "mean", "worst", "n_diverged", "n_evaluated", "wall_s"]
    pop = np.load(os.path.join(out, "population.npz"))
    assert pop["chromosomes"].shape == (5, 6, 63) and pop["fitness"].shape == (5, 6)
    # the written config.toml reproduces the run; the CLI builds and validates one Config for it (the
    # driver, the tuner and the evaluator take it as validated)
    checks = []
    check_all = config_checks.check_all
    monkeypatch.setattr(config_checks, "check_all", lambda cfg: checks.append(cfg) or check_all(cfg))
    again = tmp_path / "again"
    r2 = cli(["tune", "--config", os.path.join(out, "config.toml"), "--no-progress", "--out", str(again)])
    assert r2.returncode == 0, r2.stderr
    assert len(checks) == 1
    assert json.loads((again / "best.json").read_text()) == best
    assert read_history(os.path.join(out, "history.csv")) == read_history(again / "history.csv")
    assert not [p for p in names if p.endswith(".tmp")]
    # a resume: the run's config.toml, the Config of the resumed run, and the checkpoint's record of
    # its configuration, read by the CLI's check before anything is written and by the driver's under
    # the run's lock
    checks.clear()
    r3 = cli(["tune", "--resume", str(again), "--no-progress"])
    assert r3.returncode == 0 and "already complete" in r3.stdout, r3.stderr
    assert len(checks) == 4


# the canonical problem for 40 generations: the signal, sent after the first 2 checkpoints, lands mid-run
# (38 generations, about 3 s, before the end)
INTERRUPT_ARGS = [*SMALL_ARGS, "--generations", "40", "--seed", "7"]


@pytest.fixture(scope="module")
def interrupt_reference(tmp_path_factory):
    """The uninterrupted run every interrupted one must equal after its resume."""
    ref = tmp_path_factory.mktemp("interrupt") / "ref"
    r = cli(["tune", *INTERRUPT_ARGS, "--out", str(ref)])
    assert r.returncode == 0, r.stderr
    return INTERRUPT_ARGS, ref


@pytest.mark.slow  # a CLI process per signal
@pytest.mark.parametrize("sig,code", [(signal.SIGKILL, -9), (signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupted_and_resumed_equals_uninterrupted(tmp_path, interrupt_reference, sig, code):
    """A ``jaxuw tune`` process signalled mid-run, then resumed (in this process), equals the
    uninterrupted run."""
    args, ref = interrupt_reference
    out = tmp_path / "cut"
    returncode, stdout, err = signal_mid_run(["tune", *args], out, sig)
    assert returncode == code and "best fitness" not in stdout, (returncode, err)
    if sig != signal.SIGKILL:
        assert "--resume" in err
    if sig == signal.SIGTERM:  # Slurm's stop: the running generation is finished and checkpointed first
        assert "terminated after" in err and not os.path.exists(out / ".jaxuw.lock")
    r = cli(["tune", *args, "--out", str(out), "--resume"])
    assert r.returncode == 0, r.stderr
    assert (out / "best.json").read_text() == (ref / "best.json").read_text()
    assert read_history(out / "history.csv") == read_history(ref / "history.csv")
    a, b = np.load(out / "population.npz"), np.load(ref / "population.npz")
    assert np.array_equal(a["chromosomes"], b["chromosomes"]) and np.array_equal(a["fitness"], b["fitness"])
    timing = json.loads((out / "timing.json").read_text())
    assert timing["evaluations"] > 0 and len(timing["earlier_calls"]) == (sig == signal.SIGTERM)
    # resuming a finished run by directory alone says so and leaves every file alone
    before = {n: (out / n).read_bytes() for n in os.listdir(out)}
    r = cli(["tune", "--resume", str(out), "--no-progress"])
    assert r.returncode == 0, r.stderr
    assert "already complete (40/40 generations)" in r.stdout
    assert {n: (out / n).read_bytes() for n in os.listdir(out)} == before


@pytest.mark.slow  # the shared GA runs
def test_resume_with_different_config_is_refused(tmp_path, shared_runs):
    out = copy_run(shared_runs.finished, tmp_path / "run")
    r = cli(["tune", *SMALL_ARGS, "--mutation", "0.5", "--out", out, "--resume"])
    assert r.returncode == 2 and "ga.mutation" in r.stderr and len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--population", "1"], "--population (ga.population): must be an integer in [2, 1000000]"),
        (["--population", "1000000000"], "--population (ga.population): must be an integer in [2, 1000000]"),
        (
            ["--population", "2", "--set", "ga.tournament=3"],
            "ga.tournament: must be in [1, ga.population = 2]",
        ),
        (["--mutation", "1.5"], "--mutation (ga.mutation): must be a probability in [0, 1]"),
        (["--set", "ga.crossover=-0.1"], "ga.crossover: must be a probability in [0, 1]"),
        (["--set", "ga.colour=1"], "unknown key 'ga.colour'"),
        (["--set", "nonsense.x=1"], "unknown key 'nonsense'"),
        (["--dt", "0"], "--dt (sim.dt): must be > 0"),
        (["--do-error", "other"], "invalid choice"),
        (["--generations", "0"], "--generations (ga.generations): must be an integer >= 1"),
    ],
)
def test_tune_bad_input_exits_2(tmp_path, args, needle):
    r = cli(["tune", *args, "--out", str(tmp_path / "run")], cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and needle in r.stderr, r.stderr
    assert os.listdir(tmp_path) == []


def test_tune_bad_config_file_and_nonempty_out(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[ga]\npopulation = 16\nmutation = [\n")
    r = cli(["tune", "--config", str(bad), "--out", str(tmp_path / "run")])
    assert r.returncode == 2 and "line" in r.stderr and "column" in r.stderr
    unknown = tmp_path / "unknown.toml"
    unknown.write_text("[ga]\npopulaton = 16\n")
    r = cli(["tune", "--config", str(unknown), "--out", str(tmp_path / "run")])
    assert r.returncode == 2 and "unknown key 'ga.populaton'" in r.stderr
    full = tmp_path / "full"
    full.mkdir()
    (full / "keep.txt").write_text("mine")
    r = cli(["tune", *SMALL_ARGS, "--out", str(full)])
    assert r.returncode == 2 and "not empty" in r.stderr
    assert os.listdir(full) == ["keep.txt"]
    assert sorted(os.listdir(tmp_path)) == ["bad.toml", "full", "unknown.toml"]


@pytest.mark.parametrize(
    "make,args,needle",
    [
        (None, ["--set", "controller.kind=pd"], "controller.kind: tune tunes"),
        (lambda d: (d / "cfgdir").mkdir(), ["--config", "cfgdir"], "--config: cannot read"),
        (
            lambda d: (d / "latin1.toml").write_bytes(b"[ga]\nseed = 1 # \xe9\n"),
            ["--config", "latin1.toml"],
            "not UTF-8",
        ),
        (lambda d: (d / "run").write_text("x"), [], "exists and is not a directory"),
    ],
)
def test_tune_bad_files_and_controller_exit_2(tmp_path, make, args, needle):
    if make:
        make(tmp_path)
    before = sorted(os.listdir(tmp_path))
    r = cli(["tune", *args, "--out", "run"], cwd=tmp_path)
    assert r.returncode == 2 and needle in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert sorted(os.listdir(tmp_path)) == before


def test_resume_with_damaged_config_is_one_line(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "config.toml").write_text("[ga\n")
    r = cli(["tune", "--resume", str(out)])
    assert r.returncode == 2 and "invalid TOML" in r.stderr and "Traceback" not in r.stderr


def test_whole_steps_are_checked_absolutely():
    from jaxuw.config import ConfigError

    with pytest.raises(ConfigError, match="whole steps"):
        from_dict({"sim": {"dt": 9.99999333e-5}})  # 600000.4 steps
    from_dict({"sim": {"dt": 1e-4}})  # 599999.99999999988 steps: fine


def test_resume_of_a_run_written_before_the_step_size_policy(tmp_path):
    """A run directory from before sim.policy existed integrated on the uniform grid: resuming it under
    the new multirate default is refused (naming sim.policy); with sim.policy=uniform it is accepted."""
    from jaxuw.config import ConfigError, to_dict
    from jaxuw.config.text import dumps_toml
    from jaxuw.run.rundir import check_run_dir

    cfg = small()
    cfg = cfg.replace(sim=dataclasses.replace(cfg.sim, policy="multirate"))
    old = to_dict(cfg)
    for key in (
        "policy",
        "coarse_dt",
        "switch_margin",
        "kernel",
        "coarse_integrator",
        "window_dt",
        "window_integrator",
    ):
        del old["sim"][key]
    (tmp_path / "config.toml").write_text(dumps_toml(old))
    with pytest.raises(ConfigError, match=r"sim\.policy \('uniform' vs 'multirate'\)"):
        check_run_dir(str(tmp_path), True, cfg)
    assert (
        check_run_dir(str(tmp_path), True, cfg.replace(sim=dataclasses.replace(cfg.sim, policy="uniform")))
        is None
    )
    # a multirate run written before sim.window_dt existed: its window part was sim.integrator at sim.dt
    older = to_dict(cfg)
    for key in ("coarse_integrator", "window_dt", "window_integrator"):
        del older["sim"][key]
    (tmp_path / "config.toml").write_text(dumps_toml(older))
    with pytest.raises(
        ConfigError, match=r"sim\.window_integrator \('rk4' vs 'qsrk5'\)"
    ):  # dt = window_dt here
        check_run_dir(str(tmp_path), True, cfg)
    same = dataclasses.replace(cfg.sim, window_dt=cfg.sim.dt, window_integrator=cfg.sim.integrator)
    assert check_run_dir(str(tmp_path), True, cfg.replace(sim=same)) is None


@pytest.mark.slow
def test_multirate_tune_resumes_like_an_uninterrupted_run(tmp_path):
    """On a grid where the multirate policy is active (SRK4 at 2.5 ms to 1 s, then QSRK5 at 0.5 ms): a run
    stopped after one generation and resumed equals the uninterrupted run, and its best fitness is the
    uniform-grid (RK4 0.1 ms) fitness of its best gains within the guard's 1e-3."""
    from jaxuw.sim.rollout import time_grid
    from jaxuw.sim.simulate import uniform_policy

    cfg = from_dict(
        {
            "task": {"duration": 2.0, "eval_window": 0.5},
            "sim": {"switch_margin": 0.5},
            "ga": {"population": 4, "generations": 3, "seed": 2},
        }
    )
    coarse, fine = time_grid(cfg.task, cfg.sim)
    assert (coarse.h, coarse.n, fine.h, fine.n) == (2.5e-3, 400, 5e-4, 2000)
    whole = tune(cfg)
    out = str(tmp_path / "run")
    first = tune(cfg, out=out, stop_after=1)
    assert not first.complete
    resumed = tune(cfg, out=out, resume=True)
    assert np.array_equal(resumed.populations, whole.populations)
    assert np.array_equal(resumed.fitnesses, whole.fitnesses)
    ref = jaxuw.evaluate(jaxuw.stack_gains([whole.best_gains]), uniform_policy(cfg))["fitness"][0]
    np.testing.assert_allclose(whole.best_fitness, ref, rtol=1e-3)  # the guard's tolerance; observed 1.1e-4


@pytest.mark.slow
@pytest.mark.parametrize("call_sizes", ["split", "powers"])
def test_fitness_bits_do_not_depend_on_the_batch(call_sizes):
    """The evaluator's programs (2, 3, 4 chromosomes per device under "split", the CPU's default; a
    power of two, >= 2, under "powers") give each row the same bits at every batch size, position and
    split into calls (what `tune --seeds` relies on to equal single-seed runs)."""
    from jaxuw.opt import ga as GA
    from jaxuw.sim.evaluator import PopulationEvaluator

    cfg = from_dict({"task": {"duration": 0.3, "eval_window": 0.2}, "evaluator": {"call_sizes": call_sizes}})
    ev = PopulationEvaluator(cfg, 11)  # rounded up to 16 on 1 or 2 devices
    nd = len(ev.devices)
    if call_sizes == "split":
        assert ev.sizes == [nd * p for p in (2, 3, 4)]
        assert sum(n for n, _ in ev.plan(9)) == 9
        if nd in (1, 2):
            assert ev.plan(9) == ([(6, 6), (3, 4)] if nd == 2 else [(4, 4), (3, 3), (2, 2)])
    else:
        assert ev.sizes == [nd * 2**k for k in range(1, 5) if nd * 2**k <= 16]
    chrom = GA.random_valid(np.random.default_rng(0), 16, 9)

    def fit(c):
        return ev(GA.chromosomes_to_gains(c, cfg.ga, 2))["fitness"]

    ref = fit(chrom)
    for n in (1, 3, 5, 6, 9):
        assert np.array_equal(fit(chrom[:n]), ref[:n]), n
    for seed in (1, 2):
        perm = np.random.default_rng(seed).permutation(16)
        assert np.array_equal(fit(chrom[perm]), ref[perm])
        assert np.array_equal(fit(chrom[perm[:7]]), ref[perm[:7]])


def test_call_plan_covers_the_batch_with_the_least_padding():
    """``call_plan`` covers n with sizes from the set, each plan no costlier (Σ size + overhead per call)
    than any other plan (brute force over small n)."""
    import itertools

    from jaxuw.sim.evaluator import CALL_OVERHEAD, call_plan

    cost = lambda plan: sum(plan) + CALL_OVERHEAD * len(plan)  # noqa: E731
    assert call_plan(0, (4, 6, 8)) == []
    for sizes, n in [((4, 6, 8), n) for n in range(1, 30)] + [((2, 3, 4), n) for n in range(1, 20)]:
        plan = call_plan(n, sizes)
        assert sum(plan) >= n and all(s in sizes for s in plan) and plan == sorted(plan, reverse=True)
        assert sum(plan) - min(plan) < n  # no call holds only padding
        others = [
            p
            for k in range(1, n // min(sizes) + 2)
            for p in itertools.combinations_with_replacement(sizes, k)
            if sum(p) >= n
        ]
        assert cost(plan) <= min(cost(p) for p in others) + 1e-12, (n, plan)
    sizes = (4, 6, 8)
    assert call_plan(9, sizes) == [6, 4] and call_plan(16, sizes) == [8, 8] and call_plan(2, sizes) == [4]

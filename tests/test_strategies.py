"""The ask/tell strategies (jaxuw.opt) and the one driver: explicit state, checkpoint, kill -9 + resume."""

import json

import numpy as np
import pytest

from jaxuw import opt
from jaxuw.config import ConfigError, from_dict
from jaxuw.opt.state import rng_array, rng_from, state_arrays, state_from_arrays
from tests.conftest import SMALL_ARGS, SMALL_CONFIG, SMALL_SURROGATE, cli, kill_mid_run, small_config
from tests.test_tune import read_history


def test_rng_state_round_trips_mid_stream():
    rng = np.random.default_rng(11)
    rng.random(3)
    rng.integers(0, 7, size=5)  # leaves a cached 32-bit word (has_uint32) in some states
    rng.bit_generator.random_raw()
    rng.integers(0, 2**31, dtype=np.uint32)
    copy = rng_from(rng_array(rng))
    assert rng_array(copy).dtype == np.uint64 and rng_array(copy).shape == (6,)
    assert np.array_equal(rng.integers(0, 10**9, size=50), copy.integers(0, 10**9, size=50))
    assert np.array_equal(rng.standard_normal(7), copy.standard_normal(7))


# (the gradient strategy compiles its gene map's Jacobian: seconds)
@pytest.mark.parametrize(
    "method", ["ga", "random", "cmaes", pytest.param("gradient", marks=pytest.mark.slow)]
)
def test_state_is_arrays_and_the_same_state_gives_the_same_ask(method):
    """No hidden state: asking twice from one state gives the same candidates, and a state written as
    arrays and read back asks the same again (what a checkpoint relies on)."""
    cfg = small_config()
    s = opt.strategy_for(method, cfg)
    state = s.init(5)
    assert all(
        isinstance(leaf, np.ndarray) or np.isscalar(leaf)
        for leaf in __import__("jax").tree_util.tree_leaves(state)
    )
    a, st_a = s.ask(state)
    b, _ = s.ask(state)
    assert np.array_equal(a, b)
    fit = np.linspace(1.0, 2.0, len(a))
    results = {"fitness": fit, "grad": np.ones((len(a), 7)), "loss": np.zeros(len(a))}
    told = s.tell(st_a, a, fit, results)
    again = state_from_arrays(s.init(0), state_arrays(told))
    c1, _ = s.ask(told)
    c2, _ = s.ask(again)
    assert np.array_equal(c1, c2)
    if method != "gradient":  # its only randomness is the starting points
        assert not np.array_equal(c1, a)


def _sphere_target(lo, hi):
    return lo + (hi - lo) * np.linspace(0.2, 0.7, len(lo))


def _sphere_run(d_target=1e-10, seed=0):
    """CMA-ES on f(x) = Σ ((g − c)/(hi − lo))² in the GA's box (no simulations): evaluations needed."""
    cfg = from_dict({"ga": {"population": 8, "generations": 1}})
    s = opt.CMAES(cfg)
    lo, hi = s.lo, s.hi
    target = _sphere_target(lo, hi)
    state = s.init(seed)
    for it in range(1, 400):
        x, state = s.ask(state)
        f = np.sum(((x - target) / (hi - lo)) ** 2, axis=1)
        state = s.tell(state, x, f, {"fitness": f})
        if f.min() < d_target:
            return it * len(x)
    return np.inf


def test_cmaes_converges_on_a_quadratic_like_cma_es_should():
    """Hansen's CMA-ES needs ~1e3 evaluations for a 7-d sphere to 1e-10 (λ = 8); a broken update
    (wrong sign, no covariance or step-size adaptation) needs far more or never gets there."""
    evals = [_sphere_run(seed=k) for k in range(3)]
    assert max(evals) < 2500, evals


@pytest.mark.slow  # 2 × 6 runs to 1e-10
def test_cmaes_needs_as_many_evaluations_as_pycma_on_the_sphere():
    """Against Hansen's reference implementation (pycma, same λ, σ0, start and box [0, 1]):
    the median number of evaluations to 1e-10 over 6 seeds within 20 % (observed: 1052 vs 1004)."""
    import cma  # pycma, the oracle (test extra)

    lo, hi = opt.gene_box(from_dict({}))
    target = _sphere_target(lo, hi)
    ref = []
    for seed in range(6):
        es = cma.CMAEvolutionStrategy(
            np.random.default_rng(seed).uniform(0, 1, len(lo)),
            0.3,
            {
                "popsize": 8,
                "bounds": [0, 1],
                "seed": seed + 1,
                "verbose": -9,
                "tolx": 0,
                "tolfun": 0,
                "tolfunhist": 0,
                "tolstagnation": 10**9,
            },
        )
        n = 0
        while n < 4000:
            x = np.asarray(es.ask())
            f = np.sum(((lo + (hi - lo) * np.clip(x, 0, 1) - target) / (hi - lo)) ** 2, axis=1)
            es.tell(list(x), list(f))
            n += len(x)
            if f.min() < 1e-10:
                break
        ref.append(n)
    ours = [_sphere_run(seed=k) for k in range(6)]
    assert np.median(ours) <= 1.2 * np.median(ref), (ours, ref)


def test_cmaes_handles_diverged_candidates_and_stays_in_the_box():
    cfg = from_dict({"ga": {"population": 6, "generations": 1}})
    s = opt.CMAES(cfg)
    state = s.init(1)
    for _ in range(20):
        x, state = s.ask(state)
        assert np.all(x >= s.lo) and np.all(x <= s.hi)
        f = np.where(np.arange(len(x)) % 2 == 0, np.inf, np.sum(x, axis=1))
        state = s.tell(state, x, f, {"fitness": f})
    assert np.all(np.isfinite(state.cov)) and np.isfinite(state.sigma)


@pytest.mark.slow
def test_unknown_method_and_a_resume_with_another_method_are_one_line(tmp_path):
    with pytest.raises(ConfigError, match="--method"):
        opt.strategy_for("annealing", from_dict(SMALL_CONFIG))
    from jaxuw.opt import tuners

    cfg = small_config()
    out = str(tmp_path / "r")
    tuners.run(cfg, "random", out=out, stop_after=1)
    with pytest.raises(ConfigError, match="tuned with random, not cmaes"):
        tuners.run(cfg, "cmaes", out=out, resume=True)
    r = cli(["tune", "--resume", out, "--method", "cmaes", "--no-progress"])
    assert r.returncode == 2 and "tuned with random" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.slow
@pytest.mark.parametrize(
    "method", ["random", "cmaes"]
)  # the gradient method's resume: the kill -9 test below
def test_stop_after_and_resume_equal_the_uninterrupted_run(method):
    from jaxuw.opt import tuners

    cfg = small_config()
    whole = tuners.run(cfg, method)
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        first = tuners.run(cfg, method, out=d, stop_after=1)
        assert not first.complete and len(first.history) == 1
        rest = tuners.run(cfg, method, out=d, resume=True)
    assert rest.complete and rest.best_fitness == whole.best_fitness
    assert np.array_equal(rest.best_genes, whole.best_genes)
    assert [r["best"] for r in rest.history] == [r["best"] for r in whole.history]


@pytest.mark.slow
@pytest.mark.parametrize("method", ["random", "cmaes", pytest.param("gradient", marks=SMALL_SURROGATE)])
def test_kill_9_and_resume_equals_uninterrupted(tmp_path, method):
    # the canonical problem: random and CMA-ES (the GA's evaluator program) for 30 iterations, so that
    # the kill after 2 lands mid-run; the gradient method (its surrogate program) for 6 iterations of
    # ~0.5 s
    n = 6 if method == "gradient" else 30
    args = ["tune", "--method", method, *SMALL_ARGS, "--generations", str(n), "--seed", "4"]
    ref = tmp_path / "ref"
    r = cli([*args, "--out", str(ref)])  # the uninterrupted run, in this process
    assert r.returncode == 0, r.stderr
    out = tmp_path / "cut"
    kill_mid_run(args, out)
    with np.load(out / "checkpoint.npz") as z:  # there at every moment of a run
        assert len(z["populations"]) < n  # killed mid-run
    r = cli(["tune", "--resume", str(out), "--no-progress"])  # the method comes from the checkpoint
    assert r.returncode == 0, r.stderr
    a, b = json.loads((out / "best.json").read_text()), json.loads((ref / "best.json").read_text())
    assert a == b and a["method"] == method
    assert read_history(out / "history.csv") == read_history(ref / "history.csv")
    pa, pb = np.load(out / "population.npz"), np.load(ref / "population.npz")
    assert np.array_equal(pa["genes"], pb["genes"]) and np.array_equal(pa["fitness"], pb["fitness"])
    r = cli(["tune", "--resume", str(out), "--no-progress"])
    assert r.returncode == 0 and f"already complete ({n}/{n} iterations)" in r.stdout, (r.stdout, r.stderr)

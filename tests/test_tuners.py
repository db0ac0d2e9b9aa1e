"""Other tuners (jaxuw.opt.tuners) on the GA's evaluator, and the differentiable surrogate (jaxuw.sim.gradient)."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxuw
from jaxuw.config import ConfigError, from_dict
from jaxuw.opt import METHODS, tuners
from jaxuw.opt.search import gene_box
from jaxuw.opt.tune import TuneResult
from jaxuw.sim.gradient import rollout_surrogate
from jaxuw.sim.simulate import as_arrays
from tests.conftest import SMALL_ARGS, SMALL_CONFIG, SMALL_SURROGATE, cli, small_config

pytestmark = SMALL_SURROGATE  # the results fixture and the evaluator's surrogate test share its program


@pytest.fixture(scope="module")
def results():
    return {m: tuners.run(small_config(seed=2), m) for m in METHODS}


@pytest.mark.slow
@pytest.mark.parametrize("method", METHODS)
def test_every_method_tunes_in_the_box_with_a_monotone_history(results, method):
    res = results[method]
    cfg = small_config()
    P, G = cfg.ga.population, cfg.ga.generations
    assert np.isfinite(res.best_fitness) and len(res.history) == G
    best = [r["best"] for r in res.history]
    assert all(b1 <= b0 for b0, b1 in zip(best, best[1:])) and best[-1] == res.best_fitness
    assert res.best_fitness == min(r["iteration_best"] for r in res.history)
    lo, hi = gene_box(cfg)
    assert np.all(res.best_genes >= lo - 1e-9) and np.all(res.best_genes <= hi + 1e-9)
    if method != "ga":
        assert res.simulations == P * G
    # one result type for every method: the GA's also names its chromosome, the others have none
    assert isinstance(res, TuneResult) and res.method == method
    assert (res.best_chromosome is not None) == (method == "ga")
    assert res.populations.shape[:2] == res.fitnesses.shape == (G, P)
    # the reported best fitness is the fitness of the reported gains: in the batched program that scored
    # it, and in simulate's single-rollout program within 1e-5 (cmaes' best, K1 = 317, ψ = 511, B = 487,
    # differs by 1.8e-6 there: the batched fused kernel's max|f̃_T2| is 3.3e-6 off the unbatched and
    # generic programs', which agree with each other to 5e-9 — a rounding difference this high-gain set
    # amplifies; its φ(0) spread is 3.7e-10)
    batch = jaxuw.evaluate(jaxuw.stack_gains([res.best_gains]), cfg)["fitness"][0]
    np.testing.assert_allclose(batch, res.best_fitness, rtol=1e-8)
    sim = jaxuw.simulate(res.best_gains, config=cfg)
    np.testing.assert_allclose(sim.fitness, res.best_fitness, rtol=1e-5)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["random", "cmaes"])
def test_a_seed_fixes_the_run(results, method):
    # (the gradient method's only randomness is its starts, drawn by RandomSearch with the same seed)
    again = tuners.run(small_config(seed=2), method)
    assert again.best_fitness == results[method].best_fitness
    other = tuners.run(small_config(seed=3), method)
    assert not np.array_equal(other.best_genes, results[method].best_genes)


@pytest.mark.slow
def test_one_entry_point_and_one_report_for_every_method(results):
    """``jaxuw.tune(cfg, method)`` is the one tuning entry point (``tuners.run`` names the method second):
    the same run, and every method's callback gets a GenerationReport per iteration; returning True
    stops the run there, resumably."""
    reports = []
    res = jaxuw.tune(small_config(seed=2), "random", callback=reports.append)
    assert res.best_fitness == results["random"].best_fitness
    assert np.array_equal(res.populations, results["random"].populations)
    assert all(isinstance(r, jaxuw.GenerationReport) for r in reports)
    assert [r.generation for r in reports] == list(range(len(res.history)))
    assert [r.best_fitness for r in reports] == [row["best"] for row in res.history]
    assert [r.simulations for r in reports] == [row["simulations"] for row in res.history]
    np.testing.assert_array_equal(reports[-1].fitness, res.fitnesses[-1])
    stopped = tuners.run(small_config(seed=2), "random", callback=lambda r: r.generation == 1)
    assert len(stopped.history) == 2 and not stopped.complete


@pytest.mark.slow
def test_surrogate_gradient_matches_finite_differences():
    """∂ log F̃ / ∂K1 and ∂ log F̃ / ∂B of the gradient tuner's program (the evaluator's
    ``program="surrogate"``: ``value_and_grad`` of :func:`rollout_surrogate` per gain set) at a
    paper-like point match central differences of its log F̃, evaluated in the same call."""
    from jaxuw.sim.evaluator import PopulationEvaluator

    cfg = small_config()
    point = np.array([5.0, 19.0, 470.0, 0.5625, 0.0566, 47.0, 27.0])  # chromosome order: K1 … B
    steps = ((0, 1e-4), (6, 1e-3))  # K1, B
    rows = [point]
    for i, h in steps:
        rows += [point + h * np.eye(7)[i], point - h * np.eye(7)[i]]
    v = np.array(rows)
    gains = jaxuw.Gains(K1=v[:, 0], K2=v[:, 1], psi=v[:, 2], gamma=v[:, 3:5], mu=v[:, 5], B=v[:, 6])
    out = PopulationEvaluator(cfg, cfg.ga.population, program="surrogate")(gains)
    for j, (i, h) in enumerate(steps):
        fd = (out["loss"][1 + 2 * j] - out["loss"][2 + 2 * j]) / (2 * h)
        np.testing.assert_allclose(out["grad"][0, i], fd, rtol=1e-4)


@pytest.mark.slow
def test_the_evaluators_surrogate_gradient_through_the_gene_map_matches_finite_differences():
    """The one evaluator's ``program="surrogate"`` returns ∂ log F̃ / ∂gains; the gradient tuner chains
    it through ∂gains/∂genes (a log-scale ``ga.genes`` range on K1 included): the result matches
    central differences of log F̃ in the genes."""
    from jaxuw.opt import ga as GA
    from jaxuw.opt.descent import GradientDescent
    from jaxuw.sim.evaluator import PopulationEvaluator

    genes_k1 = {"K1": {"low": 0.5, "high": 50.0, "scale": "log"}}
    cfg = from_dict({**SMALL_CONFIG, "ga": {**SMALL_CONFIG["ga"], "genes": genes_k1}})
    strategy = GradientDescent(cfg)
    # a population's batch: the gradient tuner's program (the gene map is applied outside it)
    P = cfg.ga.population
    ev = PopulationEvaluator(cfg, P, program="surrogate")
    genes = np.array([[200.0, 19.0, 470.0, 288.0, 29.0, 47.0, 27.0]] * P)
    out = ev(GA.genes_to_gains(genes, cfg.ga))
    grad = np.einsum("mi,mij->mj", out["grad"], strategy.gains_jacobian(genes))[0]
    for j, h in ((0, 1e-2), (6, 1e-2)):
        up, dn = genes.copy(), genes.copy()
        up[:, j] += h
        dn[:, j] -= h
        fd = (ev(GA.genes_to_gains(up, cfg.ga))["loss"][0] - ev(GA.genes_to_gains(dn, cfg.ga))["loss"][0]) / (
            2 * h
        )
        np.testing.assert_allclose(grad[j], fd, rtol=1e-4)


@pytest.mark.slow
def test_surrogate_tends_to_the_fitness_as_p_grows():
    cfg = small_config()
    plant, task = as_arrays(cfg.plant, jnp.float64), as_arrays(cfg.task, jnp.float64)
    g = as_arrays(jaxuw.PAPER_GA, jnp.float64)
    with jax.enable_x64(True):
        vals = [
            float(jnp.exp(rollout_surrogate(g, plant, task, cfg.controller, cfg.sim, p)[0]))
            for p in (2, 8, 64)
        ]
        fit = float(rollout_surrogate(g, plant, task, cfg.controller, cfg.sim)[1].fitness)
    assert vals[0] < vals[1] < vals[2] <= fit * (1 + 1e-12)  # p-means grow towards the maxima
    assert vals[2] > 0.8 * fit


@pytest.mark.slow
@pytest.mark.parametrize("loop", ["continuous", "sampled"])
def test_surrogate_is_the_p_mean_over_the_window_samples_of_the_trace(loop):
    """F̃ at p = 2 is Σ_j w_j RMS(e1_j) + Σ_j RMS(f̃_T,j) + effort_weight Σ_j RMS(τ_j) over the
    window's samples t_k ≥ T − eval_window, the final sample t = T included (the fitness's maxima
    include it too), recomputed from a trace that records every sample: on the uniform grid and on the
    sampled loop's sample grid (whose effort term, like its fitness, sums the held torques of the
    window's samples before T)."""
    from jaxuw.config.sim import SimSettings
    from jaxuw.sim.metrics import tracking_weights
    from jaxuw.sim.rollout import rollout_trace_jit

    cfg = small_config()
    task = as_arrays(cfg.task.__class__(duration=1.0, eval_window=0.5, effort_weight=0.01), jnp.float64)
    ctrl = cfg.controller
    if loop == "sampled":
        import dataclasses

        ctrl = dataclasses.replace(ctrl, rate_hz=1000.0)
    sim = SimSettings(policy="uniform", dt=5e-4, record_every=1 if loop == "continuous" else 2)
    plant, g = as_arrays(cfg.plant, jnp.float64), as_arrays(jaxuw.PAPER_GA, jnp.float64)
    with jax.enable_x64(True):
        loss, metrics = jax.jit(lambda x: rollout_surrogate(x, plant, task, ctrl, sim, 2.0))(g)
        trace, _ = rollout_trace_jit(g, plant, task, ctrl=ctrl, sim=sim)
    t = np.asarray(trace.t)
    if loop == "sampled":
        np.testing.assert_allclose(np.diff(t), 1e-3, rtol=1e-9)  # a record at every sample
    window = t >= 0.5 - 1e-9
    assert window[-1] and abs(t[-1] - 1.0) < 1e-12
    e1, ft, tau = (np.asarray(getattr(trace.signals, k))[window] for k in ("e1", "ftilde", "tau"))
    rms = lambda a: np.sqrt(np.mean(a**2, axis=0))  # noqa: E731
    if loop == "sampled":
        effort = rms(tau[:-1])  # the torque computed at t = T is never applied
    else:  # the continuous loop's time-weighted RMS: every window step, the final sample included
        effort = rms(tau)
    want = (
        np.sum(np.asarray(tracking_weights(metrics.max_abs_e1)) * rms(e1))
        + np.sum(rms(ft))
        + 0.01 * np.sum(effort)
    )
    np.testing.assert_allclose(float(jnp.exp(loss)), want, rtol=1e-9)


@pytest.mark.slow
def test_cli_method_runs_stops_resumes_and_refuses_scenarios_for_gradient(tmp_path):
    cfg = small_config()
    P, G = cfg.ga.population, cfg.ga.generations
    args = SMALL_ARGS
    r = cli(["tune", *args, "--method", "cmaes", "--out", str(tmp_path / "c")])
    assert r.returncode == 0, r.stderr
    best = json.load(open(tmp_path / "c" / "best.json"))
    assert best["method"] == "cmaes" and best["simulations"] == P * G
    assert (tmp_path / "c" / "history.csv").read_text().startswith("iteration,simulations,best")
    r = cli(["compare", "--gains-file", str(tmp_path / "c" / "best.json"), "--out", str(tmp_path / "cmp")])
    assert r.returncode == 0, r.stderr
    r = cli(["tune", *args, "--method", "random", "--stop-after", "1", "--out", str(tmp_path / "r")])
    assert r.returncode == 0 and f"stopped after 1 of {G} iterations" in r.stdout, r.stderr
    r = cli(["tune", "--resume", str(tmp_path / "r"), "--no-progress"])
    assert r.returncode == 0 and "(random, iteration" in r.stdout, r.stderr
    assert json.load(open(tmp_path / "r" / "best.json"))["simulations"] == P * G
    r = cli(["tune", "--method", "gradient", "--scenarios", "x.toml", "--out", str(tmp_path / "g")])
    assert r.returncode == 2 and "--scenarios" in r.stderr
    with pytest.raises(ConfigError, match="--method"):
        tuners.run(small_config(), "annealing")


def test_the_gradient_method_refuses_a_scenario_set_at_every_entry_point():
    """One rule, one message (jaxuw.sim.evaluator.check_program): the library's tuners.run, the
    surrogate evaluator and the check itself refuse scenarios for the gradient method before
    anything runs; the metrics program takes them."""
    from jaxuw.sim.evaluator import PopulationEvaluator, check_program

    sc = object()  # stands for a ScenarioSet: refused before it is looked at
    message = "^--scenarios: the gradient method tunes on the nominal scenario only$"
    for call in (
        lambda: check_program("surrogate", sc),
        lambda: tuners.run(small_config(), "gradient", scenarios=sc),
        lambda: PopulationEvaluator(small_config(), 2, sc, program="surrogate"),
    ):
        with pytest.raises(ConfigError, match=message):
            call()
    check_program("metrics", sc)
    with pytest.raises(ValueError, match="program: one of"):
        check_program("trace")

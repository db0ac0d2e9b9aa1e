"""Other tuners of the seven (n + 5) gains, on the same compiled population evaluator as the GA.

``jaxuw tune --method ga|random|cmaes|gradient``. Every method searches the GA's box — genes
v ∈ [1, 2^bits − 1] (K2 ≥ 2: the design condition K2 > 1), gains K1, K2, ψ, μ, B = v and
γ_j = v · gamma_scale — with ``ga.population`` candidates per iteration and ``ga.generations``
iterations, so the nominal budget is P × G simulations for every method (the GA simulates fewer:
its cache spares the elite and repeated children). Each follows evosax's ask/tell shape around an
explicit state; the host loop is :func:`run`.

* ``ga``: the paper's GA (:func:`jaxuw.tune.tune`, with checkpoint and resume).
* ``random``: uniform integer genes in the box (the GA's initial distribution), P per iteration.
* ``cmaes``: CMA-ES on continuous genes scaled to [0, 1]^d (box bounds handled by the optimiser),
  λ = P, σ0 = ``CMAES_SIGMA0`` = 0.3, seeded. Implementation: Hansen's ``cma`` (pycma) package
  [decision: the JAX library evosax would need flax and its dependencies for one optimiser;
  here the simulations are the JAX part and the strategy runs on the host between two calls of
  the compiled evaluator, where pycma — the reference implementation, NumPy only — fits as is].
* ``gradient``: P starting points (drawn like ``random``), each optimised with optax Adam on
  z ∈ R^d where gene = lo + (hi − lo)·sigmoid(z) (the box by reparametrisation), minimising the
  smooth surrogate of :mod:`jaxuw.gradient` (log of p-means of the window errors) by
  differentiating through the whole ``lax.scan`` rollout; the true fitness of every iterate is
  reported. An iterate whose gradient is not finite keeps its parameters and Adam moments
  (counted in the history's ``n_diverged``).

Resume (``--resume``), ``--stop-after``, multi-process runs and scenario sets are the GA's;
``random`` and ``cmaes`` accept ``--scenarios`` too.
"""

from __future__ import annotations

import dataclasses
import os
import time
from typing import Any, Dict, List, Optional

import numpy as np

from jaxuw.config import Config, ConfigError, dumps_toml, to_dict, validate
from jaxuw.extras import require
from jaxuw.io import atomic_write_json, atomic_write_text
from jaxuw.params import Gains

METHODS = ("ga", "random", "cmaes", "gradient")
CMAES_SIGMA0 = 0.3
GRADIENT_LR = 0.2
SURROGATE_P = 8.0
HISTORY_COLUMNS = ("iteration", "simulations", "best", "iteration_best", "n_diverged", "wall_s")


def gene_box(cfg: Config):
    """(lo, hi) of the genes (levels), shape (n + 5,): 1 … 2^bits − 1, K2 from 2 (design condition
    K2 > 1). A gain with a ``ga.genes`` range spans its levels 0 … 2^bits − 1, from the first level
    whose value meets the design condition (K2 > 1, the others > 0)."""
    from jaxuw import ga as GA

    n = len(cfg.plant.m_dry)
    d = n + 5
    code = GA.coding(cfg.ga, n)
    if not isinstance(code, GA.Layout):
        lo = np.ones(d)
        lo[1] = 2.0
        return lo, np.full(d, 2.0**cfg.ga.bits - 1)
    lo, hi = np.ones(d), np.empty(d)
    for i, (name, width, r) in enumerate(zip(code.names, code.bits, code.ranges)):
        hi[i] = 2.0**width - 1
        floor = 1.0 if name == "K2" else 0.0
        if r is None:
            lo[i] = 2.0 if name == "K2" else 1.0
            continue
        values = GA.gene_value(np.arange(2**width, dtype=np.float64), r, width, name.startswith("gamma"), code.gamma_scale)
        ok = np.flatnonzero(values > floor)
        if ok.size == 0:
            raise ConfigError(f"ga.genes.{name}: no level of the range meets the design condition {name} > {floor:g}")
        lo[i] = float(ok[0])
    return lo, hi


def genes_to_gains(genes, cfg: Config) -> Gains:
    from jaxuw import ga as GA

    return GA.genes_to_gains(np.asarray(genes, np.float64), cfg.ga)


@dataclasses.dataclass
class TunerResult:
    """Outcome of :func:`run` for any method: the best gains found and the best-so-far history
    (one row per iteration: cumulative simulations, best so far, best of the iteration)."""

    method: str
    best_gains: Gains
    best_fitness: float
    best_genes: np.ndarray
    history: List[Dict[str, Any]]
    simulations: int
    compile_s: float
    run_s: float
    out: Optional[str] = None


# ------------------------------------------------------------------------------------ strategies
class RandomSearch:
    """Uniform integer genes in the box, ``popsize`` per ask."""

    def __init__(self, cfg: Config, seed: int):
        self.lo, self.hi = gene_box(cfg)
        self.rng = np.random.default_rng(seed)
        self.popsize = cfg.ga.population

    def ask(self) -> np.ndarray:
        return self.rng.integers(self.lo.astype(int), self.hi.astype(int) + 1, size=(self.popsize, len(self.lo))) * 1.0

    def tell(self, genes, fitness) -> None:
        pass


class CMAES:
    """pycma's ``CMAEvolutionStrategy`` on genes scaled to [0, 1]^d (bounds [0, 1]); it is told
    log fitness, and a diverged candidate (fitness +inf) the finite stand-in 2·|worst finite| + 1."""

    def __init__(self, cfg: Config, seed: int, sigma0: float = CMAES_SIGMA0):
        cma = require("cma", "--method cmaes")

        self.lo, self.hi = gene_box(cfg)
        d = len(self.lo)
        x0 = np.random.default_rng(seed).uniform(0.0, 1.0, d)
        self.es = cma.CMAEvolutionStrategy(x0, sigma0, {
            "popsize": cfg.ga.population, "bounds": [0.0, 1.0], "seed": seed + 1, "verbose": -9,
            "verb_log": 0, "verb_disp": 0, "tolx": 0, "tolfun": 0, "tolfunhist": 0, "tolstagnation": 10**9})
        self._x = None

    def ask(self) -> np.ndarray:
        self._x = np.asarray(self.es.ask())
        return self.lo + (self.hi - self.lo) * np.clip(self._x, 0.0, 1.0)

    def tell(self, genes, fitness) -> None:
        f = np.asarray(fitness, np.float64)
        finite = np.isfinite(f)
        worst = f[finite].max() if finite.any() else 1.0
        f = np.where(finite, f, 2.0 * abs(worst) + 1.0)
        self.es.tell(list(self._x), list(np.log(f)))  # log: the fitness spans many decades


# ------------------------------------------------------------------------------------ the loop
def _write(out, method, cfg, best, rows, sims):
    from jaxuw.simulate import metrics_dict

    genes, fit, metrics = best
    from jaxuw.tune import history_csv

    atomic_write_text(os.path.join(out, "history.csv"), history_csv(rows, HISTORY_COLUMNS))
    atomic_write_json(os.path.join(out, "best.json"), {
        "method": method, "gains": Gains.as_dict(genes_to_gains(genes, cfg)), "fitness": float(fit),
        "genes": [float(v) for v in genes], "iteration": next(
            (r["iteration"] for r in rows if r["best"] == fit), len(rows) - 1),
        "simulations": sims, "metrics": metrics_dict(metrics) if metrics is not None else None})


def run(config: Optional[Config] = None, method: str = "ga", *, out: Optional[str] = None,
        progress: bool = False, scenarios=None, callback=None, max_simulations: Optional[int] = None) -> TunerResult:
    """Tune with ``method`` for ``ga.generations`` iterations of ``ga.population`` candidates.

    ``out`` (a fresh or empty directory) receives ``config.toml``, ``best.json`` and ``history.csv``,
    rewritten atomically after every iteration. ``callback(row)`` is called after each iteration.
    ``max_simulations`` stops the GA once it has simulated that many (its cache makes its
    generations cheaper than P simulations); the other methods simulate exactly P per iteration.
    """
    cfg = config or Config()
    validate(cfg)
    if method not in METHODS:
        raise ConfigError(f"--method: must be one of {', '.join(METHODS)} (got {method!r})")
    if method == "ga":
        return _run_ga(cfg, out, progress, scenarios, callback, max_simulations)
    from jaxuw.distributed import process_count

    if process_count() > 1:
        raise ConfigError(f"--method: {method} runs in one process only (multi-process runs are the ga method's)")
    if scenarios is not None and method == "gradient":
        raise ConfigError("--scenarios: the gradient method tunes on the nominal scenario only")
    from jaxuw.tune import check_run_dir, check_tunable

    check_tunable(cfg)
    if out is not None:
        check_run_dir(out, False, cfg)
        os.makedirs(out, exist_ok=True)
        atomic_write_text(os.path.join(out, "config.toml"), dumps_toml(to_dict(cfg)))  # method: in best.json
    seed = cfg.ga.seed
    if method == "gradient":
        return _run_gradient(cfg, seed, out, progress, callback)
    from jaxuw.tune import PopulationEvaluator

    strategy = RandomSearch(cfg, seed) if method == "random" else CMAES(cfg, seed)
    evaluator = PopulationEvaluator(cfg, cfg.ga.population, scenarios=scenarios)
    rows: List[Dict[str, Any]] = []
    best = (None, np.inf, None)
    sims, t_run, c0 = 0, time.perf_counter(), evaluator.compile_s
    bar = _bar(progress, cfg.ga.generations, method)
    for it in range(cfg.ga.generations):
        t0 = time.perf_counter()
        genes = strategy.ask()
        res = evaluator.of_gains(genes_to_gains(genes, cfg))
        strategy.tell(genes, res["fitness"])
        sims += len(genes)
        i = int(np.argmin(res["fitness"]))
        if res["fitness"][i] < best[1]:
            best = (genes[i], float(res["fitness"][i]), {k: v[i] for k, v in res.items()})
        rows.append(dict(iteration=it, simulations=sims, best=best[1], iteration_best=float(res["fitness"][i]),
                         n_diverged=int(np.sum(~np.isfinite(res["fitness"]))), wall_s=time.perf_counter() - t0))
        if out is not None and best[0] is not None:
            _write(out, method, cfg, best, rows, sims)
        _tick(bar, rows[-1], callback)
    if bar is not None:
        bar.close()
    if best[0] is None:  # every candidate diverged: say so in best.json too
        best = (genes[0], np.inf, None)
        if out is not None:
            _write(out, method, cfg, best, rows, sims)
    return TunerResult(method, genes_to_gains(best[0], cfg), best[1], np.asarray(best[0]), rows, sims,
                       evaluator.compile_s, time.perf_counter() - t_run - (evaluator.compile_s - c0), out)


def _bar(progress, total, method):
    if not progress:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, unit="it", desc=f"jaxuw tune --method {method}", dynamic_ncols=True)


def _tick(bar, row, callback):
    if bar is not None:
        bar.set_postfix(best=f"{row['best']:.4g}", diverged=row["n_diverged"])
        bar.update(1)
    if callback is not None:
        callback(row)


def _run_ga(cfg, out, progress, scenarios, callback, max_simulations=None) -> TunerResult:
    from jaxuw import ga as GA
    from jaxuw.tune import tune

    rows: List[Dict[str, Any]] = []

    def on_generation(rep):
        sims = (rows[-1]["simulations"] if rows else 0) + rep.n_evaluated
        rows.append(dict(iteration=rep.generation, simulations=sims, best=rep.best_fitness,
                         iteration_best=float(np.min(rep.fitness)), n_diverged=rep.n_diverged, wall_s=rep.wall_s))
        if callback is not None:
            callback(rows[-1])
        return max_simulations is not None and sims >= max_simulations

    res = tune(cfg, out=out, progress=progress, scenarios=scenarios, callback=on_generation)
    genes = GA.decode(GA.from_bitstring(res.best_chromosome), GA.coding(cfg.ga, len(cfg.plant.m_dry))).astype(np.float64)
    return TunerResult("ga", res.best_gains, res.best_fitness, genes, rows, rows[-1]["simulations"],
                       res.compile_s, res.run_s, out)


def _run_gradient(cfg: Config, seed: int, out, progress, callback) -> TunerResult:
    """Adam on z with gene = lo + (hi − lo) σ(z), P independent starts, one jit(vmap(grad)) per step."""
    import jax
    import jax.numpy as jnp

    optax = require("optax", "--method gradient")
    from jaxuw.gradient import rollout_surrogate
    from jaxuw.simulate import as_arrays, dtype_of, precision_context
    from jaxuw.tune import local_devices

    lo, hi = gene_box(cfg)
    P, G = cfg.ga.population, cfg.ga.generations
    genes0 = RandomSearch(cfg, seed).ask()
    u = np.clip((genes0 - lo) / (hi - lo), 1e-3, 1 - 1e-3)
    z = np.log(u / (1 - u))
    opt = optax.adam(GRADIENT_LR)
    ctrl, sim = cfg.controller, cfg.sim
    rows: List[Dict[str, Any]] = []
    best = (None, np.inf, None)
    with precision_context(sim):
        dt = dtype_of(sim)
        plant, task = as_arrays(cfg.plant, dt), as_arrays(cfg.task, dt)
        lo_j, hi_j = jnp.asarray(lo, dt), jnp.asarray(hi, dt)

        from jaxuw import ga as GA

        code = GA.coding(cfg.ga, len(cfg.plant.m_dry))

        def loss(zi):
            genes = lo_j + (hi_j - lo_j) * jax.nn.sigmoid(zi)
            if isinstance(code, GA.Layout):  # continuous levels through each gain's range
                genes = GA.layout_values(genes, code, jnp)
                gains = Gains(genes[0], genes[1], genes[2], genes[3:-2], genes[-2], genes[-1])
            else:
                gains = Gains(genes[0], genes[1], genes[2], genes[3:-2] * cfg.ga.gamma_scale, genes[-2], genes[-1])
            return rollout_surrogate(gains, plant, task, ctrl, sim, SURROGATE_P)

        def step(z, state):
            (val, metrics), grad = jax.vmap(jax.value_and_grad(loss, has_aux=True))(z)
            ok = jnp.all(jnp.isfinite(grad), axis=1) & jnp.isfinite(val)
            grad = jnp.where(ok[:, None], grad, 0.0)
            upd, new_state = opt.update(grad, state, z)
            z_new = jnp.where(ok[:, None], optax.apply_updates(z, upd), z)  # a bad iterate keeps z ...
            new_state = jax.tree_util.tree_map(  # ... and its Adam moments
                lambda a, b: jnp.where(ok.reshape((-1,) + (1,) * (a.ndim - 1)), a, b) if a.ndim >= 1 and a.shape[:1] == ok.shape else a,
                new_state, state)
            return z_new, new_state, metrics, ok

        devs = local_devices(sim)
        z = jnp.asarray(z, dt)
        if P % len(devs) == 0 and len(devs) > 1:
            from jax.sharding import Mesh, NamedSharding, PartitionSpec

            z = jax.device_put(z, NamedSharding(Mesh(np.array(devs), ("population",)), PartitionSpec("population")))
        state = opt.init(z)
        t0 = time.perf_counter()
        compiled = jax.jit(step).lower(z, state).compile()
        compile_s = time.perf_counter() - t0
        bar = _bar(progress, G, "gradient")
        t_run = time.perf_counter()
        sims = 0
        for it in range(G):
            t0 = time.perf_counter()
            genes = np.asarray(lo + (hi - lo) / (1 + np.exp(-np.asarray(z))))
            z, state, metrics, ok = compiled(z, state)
            fit = np.asarray(metrics.fitness)
            sims += P
            i = int(np.argmin(fit))
            if fit[i] < best[1]:
                best = (genes[i], float(fit[i]), {k: np.asarray(v)[i] for k, v in metrics._asdict().items()})
            rows.append(dict(iteration=it, simulations=sims, best=best[1], iteration_best=float(fit[i]),
                             n_diverged=int(np.sum(~np.isfinite(fit) | ~np.asarray(ok))),
                             wall_s=time.perf_counter() - t0))
            if out is not None and best[0] is not None:
                _write(out, "gradient", cfg, best, rows, sims)
            _tick(bar, rows[-1], callback)
        if bar is not None:
            bar.close()
    if best[0] is None:
        best = (genes[0], np.inf, None)
        if out is not None:
            _write(out, "gradient", cfg, best, rows, sims)
    return TunerResult("gradient", genes_to_gains(best[0], cfg), best[1], np.asarray(best[0]), rows, sims,
                       compile_s, time.perf_counter() - t_run, out)

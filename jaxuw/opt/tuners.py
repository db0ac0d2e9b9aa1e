"""``jaxuw tune --method ga|random|cmaes|gradient``: every tuner through the one driver.

Every method searches the GA's box — genes v ∈ [1, 2^bits − 1] (K2 ≥ 2: the design condition
K2 > 1), gains K1, K2, ψ, μ, B = v and γ_j = v · gamma_scale (or each gain's ``ga.genes`` range) —
with ``ga.population`` candidates per iteration and ``ga.generations`` iterations, so the nominal
budget is P × G simulations for every method (the driver's cache spares repeated candidates: the
GA's elite and repeated children). The strategies are in :mod:`jaxuw.opt`; each is an
``init/ask/tell`` around an explicit state (RNG included), and :func:`jaxuw.opt.drive` gives every
method the run directory, checkpoint, bit-exact resume, ``stop_after``, the callback and
multi-process runs. Every method returns a :class:`jaxuw.opt.tune.TuneResult`.

* ``ga``: the paper's GA (:class:`jaxuw.opt.GeneticAlgorithm`; :func:`jaxuw.opt.tune.tune` is this
  method with a per-generation report for its callback).
* ``random``: uniform integer genes in the box (the GA's initial distribution), P per iteration.
* ``cmaes``: CMA-ES on genes scaled to [0, 1]^d (box by reflection), λ = P, σ0 = ``CMAES_SIGMA0`` = 0.3,
  log fitness (:mod:`jaxuw.opt.search`).
* ``gradient``: P starts drawn like ``random``, each optimised with optax Adam on z ∈ R^d where
  gene = lo + (hi − lo)·sigmoid(z), minimising the smooth surrogate of :mod:`jaxuw.sim.gradient` by
  differentiating through the whole ``lax.scan`` rollout; the true fitness of every iterate is
  reported. An iterate whose gradient is not finite keeps its parameters and Adam moments
  (counted in the history's ``n_diverged``). Nominal scenario only.
"""

from __future__ import annotations

from jaxuw.config import Config, validate
from jaxuw.opt import drive, strategy_for
from jaxuw.opt.tune import TuneResult, check_tunable, result_of
from jaxuw.sim.evaluator import check_program


def run(
    config: Config | None = None,
    method: str = "ga",
    *,
    out: str | None = None,
    resume: bool = False,
    progress: bool = False,
    scenarios=None,
    callback=None,
    max_simulations: int | None = None,
    stop_after: int | None = None,
) -> TuneResult:
    """Tune with ``method`` for ``ga.generations`` iterations of ``ga.population`` candidates.

    ``out`` (a fresh or empty directory, or the run to continue with ``resume=True``) receives
    ``config.toml``, ``checkpoint.npz``, ``best.json``, ``history.csv``, ``population.npz`` and
    ``timing.json``, rewritten atomically after every iteration. ``callback(row)`` is called after
    each iteration with its history row; ``max_simulations`` stops once that many candidates have
    been simulated; ``stop_after=k`` runs at most ``k`` iterations in this call (resumable).
    """
    cfg = config or Config()
    validate(cfg)
    strategy = strategy_for(method, cfg)
    check_tunable(cfg, method)
    check_program("surrogate" if method == "gradient" else "metrics", scenarios)  # before anything is written

    def on_iteration(r, row):
        stop = callback(row) if callback is not None else None
        return stop is True or (max_simulations is not None and row["simulations"] >= max_simulations)

    d = drive(
        strategy,
        cfg,
        out=out,
        resume=resume,
        callback=on_iteration,
        progress=progress,
        stop_after=stop_after,
        scenarios=scenarios,
    )
    return result_of(d.run, cfg, out, d.compile_s, d.run_s, d.n_evaluations, d.n_traces, d.n_loaded)

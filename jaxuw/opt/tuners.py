"""``jaxuw tune --method ga|random|cmaes|gradient``: every tuner through the one driver.

Every method searches the GA's box — genes v ∈ [1, 2^bits − 1] (K2 ≥ 2: the design condition
K2 > 1), gains K1, K2, ψ, μ, B = v and γ_j = v · gamma_scale (or each gain's ``ga.genes`` range) —
with ``ga.population`` candidates per iteration and ``ga.generations`` iterations, so the nominal
budget is P × G simulations for every method (the driver's cache spares repeated candidates: the
GA's elite and repeated children). The strategies are in :mod:`jaxuw.opt`; each is an
``init/ask/tell`` around an explicit state (RNG included), and :func:`jaxuw.opt.drive` gives every
method the run directory, checkpoint, bit-exact resume, ``stop_after``, the callback and
multi-process runs. Every method returns a :class:`jaxuw.opt.tune.TuneResult`.

* ``ga``: the paper's GA (:class:`jaxuw.opt.GeneticAlgorithm`; the default of :func:`jaxuw.opt.tune.tune`).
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

from jaxuw.config import Config
from jaxuw.opt.tune import TuneResult, tune


def run(config: Config | None = None, method: str = "ga", **options) -> TuneResult:
    """``tune(config, method, **options)`` (:func:`jaxuw.opt.tune.tune`): the one tuning entry point,
    with the method named second (``out``, ``resume``, ``progress``, ``scenarios``, ``callback``,
    ``max_simulations``, ``stop_after`` as there; ``callback(report)`` gets a
    :class:`~jaxuw.opt.tune.GenerationReport` after every iteration)."""
    return tune(config, method, **options)

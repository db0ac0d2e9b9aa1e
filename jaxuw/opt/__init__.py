"""Tuners as ask/tell strategies around an explicit state, and the one driver that runs them all.

``jaxuw tune --method ga|random|cmaes|gradient``. Every method searches the GA's box with
``ga.population`` candidates per iteration for ``ga.generations`` iterations, through
:func:`~jaxuw.opt.driver.drive` (checkpoint, resume, ``--stop-after``, callback, multi-process).

* :class:`GeneticAlgorithm` — the paper's GA (:mod:`jaxuw.opt.ga`'s operators).
* :class:`RandomSearch` — uniform integer levels in the box.
* :class:`CMAES` — CMA-ES (active) on [0, 1]^d, the box by repair and penalty (:mod:`jaxuw.opt.search`).
* :class:`GradientDescent` — Adam through the rollout on a smooth surrogate (:mod:`jaxuw.opt.descent`).

Also here: the GA's coding and operators (:mod:`jaxuw.opt.ga`; the compiled evaluator they feed is
:mod:`jaxuw.sim.evaluator`), a run's record and checkpoint (:mod:`jaxuw.opt.record`), and the entry
points :func:`jaxuw.opt.tune.tune` (every method; :func:`jaxuw.opt.tuners.run` forwards to it) and
:func:`jaxuw.opt.seeds.tune_seeds` (many GA seeds in lock-step, on the same ask/tell).
"""

from jaxuw.config import ConfigError
from jaxuw.opt.descent import GradientDescent, GradientState
from jaxuw.opt.driver import Drive, drive, iterate
from jaxuw.opt.genetic import GAState, GeneticAlgorithm
from jaxuw.opt.record import Run, load_checkpoint
from jaxuw.opt.search import CMAES, CMAState, RandomSearch, RandomState, gene_box
from jaxuw.opt.state import Strategy, rng_array, rng_from

METHODS = ("ga", "random", "cmaes", "gradient")
_CLASSES = {"ga": GeneticAlgorithm, "random": RandomSearch, "cmaes": CMAES, "gradient": GradientDescent}


def strategy_for(method: str, cfg):
    """The strategy object of ``method`` for ``cfg`` (one ConfigError line for an unknown method)."""

    if method not in _CLASSES:
        raise ConfigError(f"--method: must be one of {', '.join(METHODS)} (got {method!r})")
    return _CLASSES[method](cfg)


__all__ = [
    "CMAES",
    "CMAState",
    "Drive",
    "GAState",
    "GeneticAlgorithm",
    "GradientDescent",
    "GradientState",
    "METHODS",
    "RandomSearch",
    "RandomState",
    "Run",
    "Strategy",
    "drive",
    "iterate",
    "gene_box",
    "load_checkpoint",
    "rng_array",
    "rng_from",
    "strategy_for",
]

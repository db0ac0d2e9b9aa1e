"""jaxuw: adaptive RBF-NN + disturbance-observer control of an underwater 2-link arm, tuned by a GA.

Public API (docs/reference/api.md)::

    jaxuw.simulate(gains, plant=..., task=..., controller=..., sim=..., trace=True) -> SimResult
    jaxuw.evaluate(gains_batch, config) -> metrics of a batch (the tuners' compiled, sharded evaluator)
    jaxuw.tune(config, "ga" | "random" | "cmaes" | "gradient", out=..., scenarios=...) -> TuneResult
    jaxuw.sim.scenarios.load("set.toml", config) -> ScenarioSet     (robust tuning, compare_scenarios)
    jaxuw.run.distributed.initialize(...)                            (multi-process runs)

Importing jaxuw does not change JAX's global configuration: float64 is enabled only inside jaxuw's
own calls (``jax.enable_x64`` as a context manager).
"""

from jaxuw._version import __version__
from jaxuw.config import Config, ConfigError, from_dict, to_dict, validate
from jaxuw.config.controller import Actuators, Controller, Sensors
from jaxuw.config.params import (
    GAIN_NAMES,
    PAPER_GA,
    PAPER_MANUAL,
    PAPER_PD,
    Current,
    Gains,
    PDGains,
    Plant,
    Task,
)
from jaxuw.config.settings import GASettings
from jaxuw.config.sim import SimSettings
from jaxuw.config.text import load_toml
from jaxuw.model import nlink
from jaxuw.opt import seeds, tuners
from jaxuw.opt.seeds import SeedsResult, tune_seeds
from jaxuw.opt.tune import GenerationReport, TuneResult, tune
from jaxuw.report.compare import compare, compare_scenarios, comparison_markdown, plot_run
from jaxuw.run import compile_cache, distributed
from jaxuw.sim import conditioning, scenarios
from jaxuw.sim.evaluator import evaluate
from jaxuw.sim.metrics import Metrics, Trace, fitness
from jaxuw.sim.rollout import rollout_metrics, rollout_trace
from jaxuw.sim.scenarios import ScenarioSet
from jaxuw.sim.simulate import SimResult, simulate, stack_gains

__all__ = [
    "__version__",
    "Config",
    "ConfigError",
    "from_dict",
    "load_toml",
    "to_dict",
    "validate",
    "GAIN_NAMES",
    "PAPER_GA",
    "PAPER_MANUAL",
    "PAPER_PD",
    "Controller",
    "Current",
    "Gains",
    "GASettings",
    "PDGains",
    "Actuators",
    "Sensors",
    "Plant",
    "SimSettings",
    "Task",
    "Metrics",
    "Trace",
    "fitness",
    "rollout_metrics",
    "rollout_trace",
    "SimResult",
    "evaluate",
    "simulate",
    "stack_gains",
    "GenerationReport",
    "TuneResult",
    "tune",
    "compare",
    "compare_scenarios",
    "comparison_markdown",
    "plot_run",
    "compile_cache",
    "conditioning",
    "distributed",
    "nlink",
    "scenarios",
    "seeds",
    "tuners",
    "ScenarioSet",
    "SeedsResult",
    "tune_seeds",
]

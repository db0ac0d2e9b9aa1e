"""``jaxuw tune``: the one tuning entry point (:func:`tune`, every method through the tuning driver, with
checkpoint and resume), shown here for the paper's GA.

Shape of a run (evosax-like: an explicit state, host-side operators, a compiled evaluator; the
strategy is :class:`jaxuw.opt.GeneticAlgorithm`, the loop :func:`jaxuw.opt.drive`)::

    state = ga.init(seed)                                 # the generator, nothing else yet
    for g in 0 .. G-1:
        population, state = ga.ask(state)                 # g = 0: random_valid; then selection,
                                                          # crossover, mutation, elitism
        fitness = evaluator(new chromosomes)              # one jit(vmap(rollout_metrics)) call
        state = ga.tell(state, population, fitness)
        checkpoint(state and record after g)              # atomic; then the derived files

Only chromosomes never evaluated before are simulated (the elite and any repeated child come from
the run's cache). The evaluator is compiled ahead of time for a batch of ``P − 1`` chromosomes with
elitism (``P`` without), rounded up to the number of devices times a power of two (16 for the
paper's P = 16 on 2 devices); with ``evaluator.adaptive_batch`` a generation with fewer new chromosomes
runs on a smaller compiled batch (sizes 2·devices·2^k, each compiled once, on first use). The
checkpoint is the single source of truth: ``history.csv``, ``best.json`` and ``population.npz`` are
rewritten from it, so a run killed at any moment (even between two files) and resumed ends with the
same files as an uninterrupted run.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from jaxuw.config import Config, ConfigError, validate
from jaxuw.config.params import Gains
from jaxuw.opt import strategy_for
from jaxuw.opt.driver import drive
from jaxuw.opt.record import Run
from jaxuw.sim.evaluator import check_program, local_devices
from jaxuw.sim.scenarios import ScenarioSet


@dataclasses.dataclass
class GenerationReport:
    """What the per-iteration callback of :func:`tune` receives (every method; :func:`~jaxuw.opt.seeds.tune_seeds`'s
    gets one per seed): the iteration's number,
    the best fitness so far and its gains, the iteration's mean and worst finite fitness, its diverged
    and newly simulated candidates, its wall time (s), its candidates and their fitness, and the
    candidates simulated so far."""

    generation: int
    best_fitness: float
    best_gains: dict[str, float]
    mean: float
    worst: float
    n_diverged: int
    n_evaluated: int
    wall_s: float
    population: np.ndarray
    fitness: np.ndarray
    simulations: int = 0


@dataclasses.dataclass
class TuneResult:
    """Outcome of a tuning run, of any method: :func:`tune` and each seed of
    :func:`jaxuw.opt.seeds.tune_seeds`.

    ``best_genes`` are the best candidate's gene levels, ``best_chromosome`` its bit string (the GA;
    ``None`` for the other methods), ``best_generation`` the iteration it was found in. ``history``
    rows are dicts with every column of ``history.csv`` (of any method: ``generation``/``iteration``,
    ``simulations``, ``best``, ``iteration_best``, ``mean``, ``worst``, ``n_diverged``,
    ``n_evaluated``, ``wall_s``); ``populations`` (G, P, L) and ``fitnesses`` (G, P) hold every
    iteration's candidates (chromosomes for the GA, gene levels otherwise) and fitness;
    ``simulations`` counts the whole run's simulated candidates, ``n_evaluations`` those of this call
    (a resume: the rest came from the checkpoint); ``compile_s``/``run_s`` are wall times (s);
    ``n_traces`` counts the evaluator programs traced and compiled here, ``n_loaded`` those taken from
    the program cache (:mod:`jaxuw.run.compile_cache`).
    """

    method: str
    best_gains: Gains
    best_fitness: float
    best_genes: np.ndarray
    best_chromosome: str | None
    best_generation: int
    best_metrics: dict[str, Any]
    history: list[dict[str, Any]]
    populations: np.ndarray
    fitnesses: np.ndarray
    config: Config
    out: str | None
    simulations: int = 0
    compile_s: float = 0.0
    run_s: float = 0.0
    n_evaluations: int = 0
    n_traces: int = 0
    n_loaded: int = 0
    complete: bool = True


def check_tunable(cfg: Config, method: str | None = "ga") -> None:
    """Checks of a tune configuration with ``method`` beyond :func:`validate` (host side, before
    anything is written): a method's own settings are checked for that method only (the tournament
    size is the GA's; ``None``: the method is not known yet, none of them)."""
    if cfg.controller.kind != "nn-do":
        raise ConfigError(
            f"controller.kind: tune tunes the seven gains of nn-do (got {cfg.controller.kind!r})"
        )
    if method == "ga" and cfg.ga.tournament > cfg.ga.population:
        raise ConfigError(
            f"ga.tournament: must be in [1, ga.population = {cfg.ga.population}] (got {cfg.ga.tournament})"
        )
    if method == "gradient" and cfg.task.terms:
        raise ConfigError(
            "fitness.terms: the gradient method descends a smooth surrogate of eq. 40; tune a weighted "
            "objective with --method ga, random or cmaes"
        )
    local_devices(cfg.evaluator)


def report_of(run: Run, row: dict[str, Any]) -> GenerationReport:
    """The :class:`GenerationReport` of a run's last iteration, whose history row is ``row``."""
    return GenerationReport(
        row["generation"],
        row["best"],
        run.best_record()["gains"],
        row["mean"],
        row["worst"],
        row["n_diverged"],
        row["n_evaluated"],
        row["wall_s"],
        run.candidates[-1],
        run.metrics[-1]["fitness"],
        row["simulations"],
    )


def tune(
    config: Config | None = None,
    method: str = "ga",
    *,
    out: str | None = None,
    resume: bool = False,
    callback: Callable[[GenerationReport], Any] | None = None,
    progress: bool = False,
    stop_after: int | None = None,
    scenarios: ScenarioSet | None = None,
    max_simulations: int | None = None,
) -> TuneResult:
    """Tune ``config``'s gains with ``method`` (default ``"ga"``: the paper's GA with the paper's
    settings, docs/MODEL.md §5; ``"random"``, ``"cmaes"``, ``"gradient"``: :mod:`jaxuw.opt.tuners`) for
    ``ga.generations`` iterations of ``ga.population`` candidates. The one tuning entry point:
    ``jaxuw.tune``, :func:`jaxuw.opt.tuners.run` and ``jaxuw tune`` run it.

    ``out``: run directory (``config.toml``, ``best.json``, ``history.csv``, ``population.npz``,
    ``checkpoint.npz``, ``timing.json``), written atomically after every iteration; ``None`` keeps
    everything in memory. ``resume=True`` continues the run in ``out`` (same configuration only).
    ``callback(report)`` is called after every iteration with a :class:`GenerationReport`; if it
    returns ``True`` the run stops there (like ``stop_after``: resumable).
    ``stop_after=k`` evaluates at most ``k`` iterations in this call and returns
    (``TuneResult.complete`` False if iterations remain): a later ``resume=True`` call continues
    exactly where it stopped (e.g. a chain of time-limited cluster jobs). ``max_simulations`` stops
    once that many candidates have been simulated.

    ``scenarios`` (a :class:`~jaxuw.sim.scenarios.ScenarioSet`): robust tuning — every candidate is
    simulated on every scenario (population × scenarios in one compiled call) and its fitness is
    the set's aggregate (worst, mean or a quantile; ``+inf`` if it diverges in any scenario). The
    run directory then also holds ``scenarios.toml``, and a resume must use the same set.

    In a multi-process run (:mod:`jaxuw.run.distributed`) every process calls ``tune`` with the same
    arguments; process 0 alone reads and writes ``out``, and every process returns the same result.
    """
    cfg = config or Config()
    validate(cfg)
    strategy = strategy_for(method, cfg)
    check_tunable(cfg, method)  # reported before anything is written
    check_program("surrogate" if method == "gradient" else "metrics", scenarios)

    def on_iteration(run, row):
        stop = callback is not None and callback(report_of(run, row)) is True
        return stop or (max_simulations is not None and row["simulations"] >= max_simulations)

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


def result_of(
    run: Run,
    cfg: Config,
    out: str | None,
    compile_s: float,
    run_s: float,
    n_evals: int,
    n_traces: int,
    n_loaded: int = 0,
) -> TuneResult:
    """The :class:`TuneResult` of a run's state (any strategy)."""
    best = run.best_record()
    g, i = run.best()
    s = run.strategy
    return TuneResult(
        method=s.name,
        best_gains=Gains.from_dict(best["gains"]),
        best_fitness=best["fitness"],
        best_genes=np.asarray(s.genes(run.candidates[g][i]), np.float64),
        best_chromosome=best.get("chromosome"),
        best_generation=best[s.iteration_column],
        best_metrics=best["metrics"],
        history=run.history(),
        populations=np.stack(run.candidates),
        fitnesses=np.stack([m["fitness"] for m in run.metrics]),
        config=cfg,
        out=out,
        simulations=int(sum(run.n_evaluated)),
        compile_s=compile_s,
        run_s=run_s,
        n_evaluations=n_evals,
        n_traces=n_traces,
        n_loaded=n_loaded,
        complete=len(run) >= cfg.ga.generations,
    )

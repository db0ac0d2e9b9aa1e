"""``jaxuw tune --seeds N``: N independent GA runs in lock-step, one evaluator call per generation.

A late GA generation has only 3–9 new chromosomes, so one run leaves most of a compiled batch idle
(and pays the per-step fixed cost for a handful of lanes). N seeds side by side fill it: every
generation, the new chromosomes of all N runs go through **one** evaluator call. Each run keeps its
own state (RNG, cache, checkpoint), so ``DIR/seed-K/`` holds exactly the files of
``jaxuw tune --seed K`` — bit-identical to them where the fused kernel applies (a chromosome's
fitness bits do not depend on the batch it runs in, ``tests/test_tune.py``); elsewhere (the generic
step, scenario sets) the lock-step makes one call per seed on the single-seed program, which keeps
the identity at the cost of the speed-up.

Layout of a multi-seed run directory::

    DIR/config.toml       the base configuration (ga.seed = the first seed)
    DIR/seeds.json        {"seeds": [...]}: marks the run; ``jaxuw tune --resume DIR`` continues all
    DIR/seed-K/           config.toml, checkpoint.npz, best.json, history.csv, population.npz, timing.json
    DIR/seeds.csv         seed, best fitness, generation found, gains, chromosome (every generation)
    DIR/seeds.png, .pdf   best-fitness curves and the gains' spread across seeds, written by
                          :func:`jaxuw.report.seeds_figure.write_seeds_figure` (the CLI does; needs matplotlib)
    DIR/timing.json       the whole run's compile and run time

Each ``seed-K/`` is also an ordinary run directory: ``jaxuw tune --resume DIR/seed-K`` continues
that seed alone. The loop is the driver's (:func:`jaxuw.opt.driver.iterate`) over all the runs.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
from collections.abc import Callable
from typing import Any

import jax
import numpy as np

from jaxuw._version import __version__
from jaxuw.config import Config, ConfigError, validate
from jaxuw.config.params import gain_names
from jaxuw.opt.driver import evaluator_of, iterate, progress_bar
from jaxuw.opt.genetic import GeneticAlgorithm
from jaxuw.opt.record import Run, history_csv, load_checkpoint, save_iteration
from jaxuw.opt.tune import GenerationReport, TuneResult, check_tunable, report_of, result_of
from jaxuw.run.distributed import process_count
from jaxuw.run.io import atomic_write_json, atomic_write_text
from jaxuw.run.rundir import (
    RunWriteError,
    check_run_dir,
    claim_run_dir,
    open_run_dir,
    write_timing,
)
from jaxuw.sim import kernel
from jaxuw.sim.scenarios import ScenarioSet

SEEDS_FILE = "seeds.json"
MAX_SEEDS = 1000


def summary_columns(n_links: int = 2):
    """``seeds.csv``'s columns: seed, best fitness, generation found, generations done, the gains, chromosome."""
    return (
        "seed",
        "best_fitness",
        "best_generation",
        "generations_done",
        *gain_names(n_links),
        "chromosome",
    )


SUMMARY_COLUMNS = summary_columns(2)  # the paper's 2-link arm


@dataclasses.dataclass
class SeedsResult:
    """Outcome of :func:`tune_seeds`: one :class:`~jaxuw.opt.tune.TuneResult` per seed (in seed order) and
    the shared timings (s). ``n_calls``: evaluator calls made (one per generation on the lock-step path)."""

    seeds: list[int]
    results: list[TuneResult]
    out: str | None
    compile_s: float
    run_s: float
    n_evaluations: int
    n_calls: int
    lockstep: bool

    rows: list[dict[str, Any]]  # seeds.csv's rows

    @property
    def complete(self) -> bool:
        return all(r.complete for r in self.results)


def seed_dir(out: str, seed: int) -> str:
    return os.path.join(out, f"seed-{seed}")


def saved_seeds(out: str) -> list[int] | None:
    """The seeds of the multi-seed run in ``out`` (``None`` if ``out`` holds none)."""
    path = os.path.join(out, SEEDS_FILE)
    if not os.path.exists(path):
        return None
    try:
        with open(path) as fh:
            seeds = json.load(fh)["seeds"]
        return [int(s) for s in seeds]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"--resume: cannot read {path!r} ({type(exc).__name__}: {exc})") from None


def check_seeds(n: Any) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= int(n) <= MAX_SEEDS:
        raise ConfigError(f"--seeds: must be an integer in [1, {MAX_SEEDS}] (got {n!r})")
    return int(n)


def seed_configs(cfg: Config, n: int) -> list[Config]:
    """``cfg`` with ga.seed, ga.seed + 1, …, ga.seed + n − 1."""
    return [cfg.replace(ga=dataclasses.replace(cfg.ga, seed=cfg.ga.seed + k)) for k in range(n)]


def check_seeds_file(out: str, resume: bool, cfgs: list[Config]) -> None:
    """The multi-seed directory itself: a fresh run's is new or empty, a resumed run's ``seeds.json``
    names the same seeds."""
    if not resume:
        check_run_dir(out, False, cfgs[0])  # new or empty
        return
    seeds = [c.ga.seed for c in cfgs]
    have = saved_seeds(out) if os.path.isdir(out) else None
    if have is None:
        raise ConfigError(
            f"--resume: {out!r} holds no multi-seed run (no {SEEDS_FILE}); resume a single run "
            "without --seeds"
        )
    if have != seeds:
        raise ConfigError(
            f"--seeds: the run in {out!r} has seeds {have[0]}…{have[-1]} ({len(have)}); "
            f"got {seeds[0]}…{seeds[-1]} ({len(seeds)})"
        )


def check_seeds_dir(out: str, resume: bool, cfgs: list[Config]) -> list[str | None]:
    """Validate a multi-seed run directory; returns each seed's checkpoint path (or None: starts fresh)."""
    check_seeds_file(out, resume, cfgs)
    return [
        check_run_dir(seed_dir(out, c.ga.seed), True, c)
        if resume and os.path.isdir(seed_dir(out, c.ga.seed))
        else None
        for c in cfgs
    ]


def tune_seeds(
    config: Config | None = None,
    seeds: int = 8,
    *,
    out: str | None = None,
    resume: bool = False,
    progress: bool = False,
    stop_after: int | None = None,
    scenarios: ScenarioSet | None = None,
    callback: Callable[[list[GenerationReport]], Any] | None = None,
) -> SeedsResult:
    """Run ``seeds`` GAs (seeds ``config.ga.seed`` … ``+ seeds − 1``) in lock-step (module docstring).

    ``out``: the multi-seed run directory (``None``: in memory). ``resume``: continue every seed in
    ``out``. ``stop_after=k``: at most k generations (of every seed) now. ``callback(reports)`` after every
    lock-step generation, with the :class:`~jaxuw.opt.tune.GenerationReport` of each seed that
    advanced (seed order), as :func:`~jaxuw.opt.tune.tune` gives one; returning ``True`` stops
    there, resumably.
    One process only (not with :mod:`jaxuw.run.distributed`).
    """
    cfg = config or Config()
    validate(cfg)
    check_tunable(cfg)
    n = check_seeds(seeds)
    if stop_after is not None and stop_after < 1:
        raise ConfigError(f"--stop-after: must be an integer >= 1 (got {stop_after})")
    if process_count() > 1:
        raise ConfigError("--seeds: runs in one process (not with --coordinator/--num-processes)")
    cfgs = seed_configs(cfg, n)
    locks = []  # every lock taken (a release is idempotent)
    try:
        cks = [None] * n
        if out is not None:
            check_seeds_file(out, resume, cfgs)
            claimed = []
            for k, c in enumerate(cfgs):  # each seed's directory as a single run's, under its own lock
                d = seed_dir(out, c.ga.seed)
                lock, cks[k] = claim_run_dir(
                    d,
                    resume and os.path.isdir(d),
                    c,
                    scenarios,
                    log=lambda line: print(line, file=sys.stderr),
                )
                claimed.append(lock)
                locks += [lock] if lock is not None else []
            locks.append(open_run_dir(out, cfg, scenarios))
            if not os.path.exists(os.path.join(out, SEEDS_FILE)):
                atomic_write_json(os.path.join(out, SEEDS_FILE), {"seeds": [c.ga.seed for c in cfgs]})
            # the seeds' locks are held until this call returns: a `jaxuw tune --resume DIR/seed-K`
            # beside this run exits 2
            for c, lock in zip(cfgs, claimed):
                opened = open_run_dir(seed_dir(out, c.ga.seed), c, scenarios, lock)
                locks += [opened] if lock is None else []
        runs = [
            load_checkpoint(ck, GeneticAlgorithm(c), c, scenarios)
            if ck
            else Run(GeneticAlgorithm(c), c, scenarios)
            for ck, c in zip(cks, cfgs)
        ]
        return _lockstep(cfg, cfgs, runs, out, progress, stop_after, scenarios, callback)
    finally:
        for lock in locks:
            lock.release()


def _lockstep(cfg, cfgs, runs, out, progress, stop_after, scenarios, callback) -> SeedsResult:
    ga = cfg.ga
    per_run = runs[0].strategy.batch  # the population, less the elite
    # one call for every seed where a row's bits do not depend on its batch (the fused kernel); else
    # one call per seed on the single-seed run's own program, so that seed-K/ still equals it
    lockstep = scenarios is None and kernel.applies(cfg.plant, cfg.controller, cfg.sim)
    # generation 0 evaluates whole populations: one call holds them all
    evaluator = evaluator_of(
        runs[0].strategy, cfg, scenarios, batch=ga.population * len(runs) if lockstep else per_run
    )
    if out is not None:
        for r, c in zip(runs, cfgs):
            if len(r):  # derived files of a run killed between its checkpoint and them
                save_iteration(r, seed_dir(out, c.ga.seed), ga.generations, resume_dir=out)
    bar = progress_bar(
        progress, ga.generations, min(len(r) for r in runs), "gen", f"jaxuw tune --seeds {len(runs)}"
    )
    calls0 = evaluator.n_calls

    def save(i):
        if out is not None:
            save_iteration(runs[i], seed_dir(out, cfgs[i].ga.seed), ga.generations, resume_dir=out)

    def after(advanced, elapsed):
        rows = _summary(runs, cfgs)
        if out is not None:
            _write_summary(out, rows, len(cfg.plant.m_dry))
        new = sum(runs[i].n_evaluated[-1] for i in advanced)
        reports = [report_of(runs[i], runs[i].history()[-1]) for i in advanced] if callback else []
        stop = callback is not None and callback(reports) is True
        return stop, dict(best=f"{min(r['best_fitness'] for r in rows):.4g}", new=new)

    try:
        it = iterate(
            runs,
            evaluator,
            ga.generations,
            together=lockstep,
            stop_after=stop_after,
            bar=bar,
            save=save,
            after=after,
        )
    finally:
        if bar is not None:
            bar.close()
    n_evals, run_s = it.n_evaluations, it.run_s
    compile_s = evaluator.compile_s
    results = [
        result_of(
            r,
            c,
            seed_dir(out, c.ga.seed) if out else None,
            compile_s,
            run_s,
            k,
            evaluator.n_traces,
            evaluator.n_loaded,
        )
        for r, c, k in zip(runs, cfgs, n_evals)
    ]
    res = SeedsResult(
        [c.ga.seed for c in cfgs],
        results,
        out,
        compile_s,
        run_s,
        sum(n_evals),
        evaluator.n_calls - calls0,
        lockstep,
        _summary(runs, cfgs),
    )
    if out is not None and it.count:
        timing = {
            "compile_s": compile_s,
            "run_s": run_s,
            "evaluations": sum(n_evals),
            "calls": res.n_calls,
            "seeds": len(runs),
            "lockstep": lockstep,
            "devices": len(evaluator.devices),
            "processes": 1,
            "scenarios": scenarios.size if scenarios else 1,
            "device_kind": str(evaluator.devices[0].platform),
            "jax_version": jax.__version__,
            "jaxuw_version": __version__,
            "precision": cfg.sim.precision,
        }
        write_timing(out, timing)
        for c, k in zip(cfgs, n_evals):  # each seed's share; the times are the lock-step run's
            write_timing(
                seed_dir(out, c.ga.seed), {**timing, "evaluations": k, "lockstep_run": os.path.abspath(out)}
            )
    return res


def _summary(runs, cfgs) -> list[dict[str, Any]]:
    rows = []
    for r, c in zip(runs, cfgs):
        b = r.best_record()
        rows.append(
            {
                "seed": c.ga.seed,
                "best_fitness": b["fitness"],
                "best_generation": b["generation"],
                "generations_done": len(r),
                **b["gains"],
                "chromosome": b["chromosome"],
            }
        )
    return rows


def _write_summary(out: str, rows, n_links: int) -> None:
    path = os.path.join(out, "seeds.csv")
    try:
        atomic_write_text(path, history_csv(rows, summary_columns(n_links)))
    except OSError as exc:
        raise RunWriteError(
            f"cannot write {path} ({exc.strerror or exc}); every seed's checkpoint is complete: "
            f"free space, then continue with: jaxuw tune --resume {out}"
        ) from None


def report(res: SeedsResult) -> str:
    """The terminal summary: one row per seed, the spread of the best fitness, the timings."""
    gains = gain_names(len(res.results[0].config.plant.m_dry))
    head = ["seed", "best fitness", "gen", *gains]
    rows = [head] + [
        [str(r["seed"]), f"{r['best_fitness']:.6g}", str(r["best_generation"])] + [f"{r[k]:g}" for k in gains]
        for r in res.rows
    ]
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in rows]
    fit = np.array([r["best_fitness"] for r in res.rows])
    ok = fit[np.isfinite(fit)]
    if ok.size:
        lines.append(
            f"best fitness over {len(fit)} seeds: min {ok.min():.6g}, median {np.median(ok):.6g}, "
            f"max {ok.max():.6g} (max/min {ok.max() / ok.min():.3g})"
        )
    how = "one call per generation for all seeds" if res.lockstep else "one call per seed and generation"
    lines.append(
        f"compile {res.compile_s:.1f} s, run {res.run_s:.1f} s, {res.n_evaluations} simulations in "
        f"{res.n_calls} calls ({how})" + (f"; wrote {res.out}" if res.out else "")
    )
    return "\n".join(lines)

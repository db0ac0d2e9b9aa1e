"""The one tuning loop: ask → evaluate (new candidates only) → tell → checkpoint → callback/progress.

:func:`iterate` is that loop, for one run or for many in lock-step (:func:`jaxuw.opt.seeds.tune_seeds`:
every seed's new candidates in one evaluator call). Every strategy (:mod:`jaxuw.opt`) runs through
:func:`drive`, which gives it one run, so every method gets the same run
directory, atomic checkpoint after each iteration, bit-exact resume (also after ``kill -9``),
``stop_after``, the per-iteration callback and multi-process runs (:mod:`jaxuw.run.distributed`: every
process runs the same loop on the same state, the evaluator spans all their devices, process 0
alone reads and writes the run directory and the checkpoint travels from it to the others).
"""

from __future__ import annotations

import dataclasses
import io
import sys
import time
from collections.abc import Callable
from typing import Any

import jax
import numpy as np

from jaxuw._version import __version__
from jaxuw.config import Config, ConfigError, validate
from jaxuw.opt.record import Run, load_checkpoint, save_iteration, write_outputs
from jaxuw.run.distributed import any_process, broadcast_bytes, is_leader, on_leader, process_count
from jaxuw.run.manifest import up_to_date, write_manifest
from jaxuw.run.rundir import claim_run_dir, open_run_dir, write_timing
from jaxuw.sim.evaluator import PopulationEvaluator


def evaluator_of(strategy, cfg: Config, scenarios=None, batch: int | None = None) -> PopulationEvaluator:
    """The compiled evaluator a strategy's iterations need: its ``program`` for ``strategy.batch``
    candidates (``batch``: another count, as several runs' in one call), every adaptive batch size
    compiled at the start where it asks (``precompile``: a GA's late generations are small, so every
    size gets used)."""
    return PopulationEvaluator(
        cfg,
        strategy.batch if batch is None else batch,
        scenarios,
        program=strategy.program,
        precompile=strategy.precompile,
    )


@dataclasses.dataclass
class Drive:
    """What :func:`drive` returns: the run's record and this call's numbers."""

    run: Run
    compile_s: float
    run_s: float
    n_evaluations: int
    n_traces: int
    n_loaded: int = 0  # programs taken from the program cache (jaxuw.run.compile_cache)


def evaluate_pending(
    evaluator, pendings: list[list[np.ndarray]], together: bool, decoders: list[Callable]
) -> list[dict[str, np.ndarray]]:
    """Fresh metrics for each run's pending candidates, decoded to gains by its run's decoder (the
    strategy's ``gains``) before the evaluator: one evaluator call for all of them (``together``: runs
    of one coding) or one per run; ``{}`` for a run with none."""
    if not together:
        return [evaluator(dec(np.stack(p))) if p else {} for p, dec in zip(pendings, decoders)]
    flat = [c for p in pendings for c in p]
    if not flat:
        return [{} for _ in pendings]
    every = evaluator(decoders[0](np.stack(flat)))
    out, lo = [], 0
    for p in pendings:
        out.append({k: v[lo : lo + len(p)] for k, v in every.items()} if p else {})
        lo += len(p)
    return out


@dataclasses.dataclass
class Iterations:
    """What :func:`iterate` did: ``count`` iterations run in this call, the candidates simulated per
    run, the run time (s, compilation apart)."""

    count: int
    n_evaluations: list[int]
    run_s: float


def iterate(
    runs: list[Run],
    evaluator,
    total: int,
    *,
    together: bool = False,
    stop_after: int | None = None,
    bar=None,
    save: Callable[[int], None] | None = None,
    after: Callable[[list[int], float], tuple[bool, dict[str, Any]]] | None = None,
) -> Iterations:
    """The one tuning loop, for one run or many in lock-step: every iteration, each unfinished run asks
    its strategy for candidates, the candidates never evaluated before are simulated (all runs' in one
    evaluator call with ``together``, else one call per run), each run tells its strategy and records
    the iteration; then ``save(i)`` for each run that advanced (its checkpoint and files) and
    ``after(advanced, elapsed) -> (stop, progress postfix)``. Stops when every run has ``total``
    iterations, after ``stop_after`` iterations, or when ``after`` says so (resumably)."""
    t_run, compile0 = time.perf_counter(), evaluator.compile_s
    n_evals, count = [0] * len(runs), 0
    while any(len(r) < total for r in runs) and (stop_after is None or count < stop_after):
        count += 1
        t0 = time.perf_counter()
        active = [i for i, r in enumerate(runs) if len(r) < total]
        asked = {i: runs[i].strategy.ask(runs[i].state) for i in active}
        pendings = {i: runs[i].pending(asked[i][0]) for i in active}
        fresh = evaluate_pending(
            evaluator, [pendings[i] for i in active], together, [runs[i].strategy.gains for i in active]
        )
        told = {}
        for i, f in zip(active, fresh):
            (candidates, state), r = asked[i], runs[i]
            metrics = r.assemble(candidates, pendings[i], f)
            told[i] = (metrics, r.strategy.tell(state, candidates, metrics["fitness"], metrics))
        wall = time.perf_counter() - t0
        for i in active:
            runs[i].add(asked[i][0], told[i][0], len(pendings[i]), wall, told[i][1])
            n_evals[i] += len(pendings[i])
            if save is not None:
                save(i)
        stop, postfix = after(active, time.perf_counter() - t_run) if after is not None else (False, {})
        stop = any_process(stop)  # a signal to any process of a jax.distributed run stops them all here
        if bar is not None:
            bar.set_postfix(**postfix)
            bar.update(1)
        if stop:
            break  # the caller has enough: stop here, resumably
    run_s = time.perf_counter() - t_run - (evaluator.compile_s - compile0)  # compile reported apart
    return Iterations(count, n_evals, run_s)


def progress_bar(progress: bool, total: int, initial: int, unit: str, desc: str):
    """A tqdm bar on process 0 when ``progress`` (else ``None``)."""
    if not (progress and is_leader()):
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, unit=unit, desc=desc, dynamic_ncols=True)


def drive(
    strategy,
    cfg: Config,
    *,
    out: str | None = None,
    resume: bool = False,
    callback: Callable[[Run, dict[str, Any]], Any] | None = None,
    progress: bool = False,
    stop_after: int | None = None,
    scenarios=None,
) -> Drive:
    """Run ``strategy`` for ``cfg.ga.generations`` iterations (``out``, ``resume``, ``stop_after``,
    ``scenarios`` as in :func:`jaxuw.opt.tune.tune`). ``callback(run, row)`` is called after every
    iteration (``row``: the history row); if it returns ``True`` the run stops there, resumably."""
    validate(cfg)
    if stop_after is not None and stop_after < 1:
        raise ConfigError(f"--stop-after: must be an integer >= 1 (got {stop_after})")
    writes = out is not None and is_leader()
    lock, loaded = [None], [None]

    def prepare_run_dir():  # process 0 only; a ConfigError reaches every process
        if out is None:
            return None
        lock[0], ck = claim_run_dir(
            out, resume, cfg, scenarios, log=lambda line: print(line, file=sys.stderr)
        )
        if ck:
            loaded[0] = load_checkpoint(ck, strategy, cfg, scenarios)  # a damaged one is reported to all
        lock[0] = open_run_dir(out, cfg, scenarios, lock[0])  # held until this call returns
        return ck

    try:
        ck = on_leader(prepare_run_dir)
        if ck is None:
            run = Run(strategy, cfg, scenarios)
        elif process_count() == 1:
            run = loaded[0]
        else:  # the checkpoint travels from process 0: no shared file system needed
            blob = broadcast_bytes(open(ck, "rb").read() if is_leader() else None)
            run = Run.load(io.BytesIO(blob), strategy, cfg, scenarios)
        return _loop(run, strategy, cfg, out, writes, progress, callback, stop_after, scenarios)
    finally:
        if lock[0] is not None:
            lock[0].release()


def _loop(run: Run, strategy, cfg, out, writes, progress, callback, stop_after, scenarios) -> Drive:
    total = cfg.ga.generations
    if writes and len(run) and (len(run) < total or not up_to_date(out)):
        write_outputs(run, out)  # derived files of a run stopped between its checkpoint and them
        if len(run) >= total:  # a finished run: no later iteration rewrites the manifest
            write_manifest(out)
    evaluator = evaluator_of(strategy, cfg, scenarios)
    desc = "jaxuw tune" + ("" if strategy.name == "ga" else f" --method {strategy.name}")
    bar = progress_bar(progress, total, len(run), "gen" if strategy.name == "ga" else "it", desc)

    def save(i):
        if writes:
            save_iteration(run, out, total)

    def after(advanced, elapsed):
        row = run.history()[-1]
        done = sum(run.n_evaluated) - n_before
        postfix = dict(
            best=f"{row['best']:.4g}",
            diverged=row["n_diverged"],
            evals_per_s=f"{done / max(elapsed, 1e-9):.2f}",
        )
        return callback is not None and callback(run, row) is True, postfix

    n_before = sum(run.n_evaluated)
    try:
        it = iterate([run], evaluator, total, stop_after=stop_after, bar=bar, save=save, after=after)
    finally:
        if bar is not None:
            bar.close()
    n_evals, run_s = it.n_evaluations[0], it.run_s
    if writes and it.count:  # a resume of a finished run leaves its files alone
        write_timing(
            out,
            {
                "method": strategy.name,
                "compile_s": evaluator.compile_s,
                "run_s": run_s,
                "evaluations": n_evals,
                "evaluations_per_s": n_evals / run_s if run_s > 0 else None,
                "devices": len(evaluator.devices),
                "processes": process_count(),
                "scenarios": scenarios.size if scenarios else 1,
                "device_kind": str(evaluator.devices[0].platform),
                "jax_version": jax.__version__,
                "jaxuw_version": __version__,
                "precision": cfg.sim.precision,
                "programs_compiled": evaluator.n_traces,
                "programs_loaded": evaluator.n_loaded,
            },
        )
    return Drive(run, evaluator.compile_s, run_s, n_evals, evaluator.n_traces, evaluator.n_loaded)

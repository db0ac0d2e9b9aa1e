"""The one tuning loop: ask → evaluate (new candidates only) → tell → checkpoint → callback/progress.

Every strategy (:mod:`jaxuw.opt`) runs through :func:`drive`, so every method gets the same run
directory, atomic checkpoint after each iteration, bit-exact resume (also after ``kill -9``),
``stop_after``, the per-iteration callback and multi-process runs (:mod:`jaxuw.run.distributed`: every
process runs the same loop on the same state, the evaluator spans all their devices, process 0
alone reads and writes the run directory and the checkpoint travels from it to the others).
"""

from __future__ import annotations

import dataclasses
import io
import os
import time
from typing import Any, Callable, Dict, Optional

import jax
import numpy as np

from jaxuw._version import __version__
from jaxuw.config import Config, ConfigError, validate
from jaxuw.opt.record import Run, load_checkpoint, save_iteration, write_outputs
from jaxuw.run.distributed import broadcast_bytes, is_leader, on_leader, process_count
from jaxuw.run.rundir import check_run_dir, check_scenarios, open_run_dir, write_timing


@dataclasses.dataclass
class Drive:
    """What :func:`drive` returns: the run's record and this session's numbers."""

    run: Run
    compile_s: float
    run_s: float
    n_evaluations: int
    n_traces: int
    n_loaded: int = 0  # programs taken from the program cache (jaxuw.run.compile_cache)


def evaluate_iteration(run: Run, evaluator, candidates):
    """Metrics of ``candidates``, simulating only those not in the run's cache (each unique one once)."""

    pending = run.pending(candidates)
    fresh = evaluator(np.stack(pending)) if pending else {}
    return run.assemble(candidates, pending, fresh), len(pending)


def drive(strategy, cfg: Config, *, out: Optional[str] = None, resume: bool = False,
          callback: Optional[Callable[[Run, Dict[str, Any]], Any]] = None, progress: bool = False,
          stop_after: Optional[int] = None, scenarios=None) -> Drive:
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
        ck = check_run_dir(out, resume, cfg)
        check_scenarios(ck, scenarios)
        if ck:
            loaded[0] = load_checkpoint(ck, strategy, cfg, scenarios)  # a damaged one is reported to all
        lock[0] = open_run_dir(out, cfg, scenarios)  # held until this call returns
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
    if writes and len(run) and (len(run) < total or not os.path.exists(os.path.join(out, "best.json"))):
        write_outputs(run, out)  # derived files of a run killed between its checkpoint and them
    evaluator = strategy.evaluator(scenarios)
    bar = None
    if progress and is_leader():
        from tqdm.auto import tqdm

        desc = "jaxuw tune" + ("" if strategy.name == "ga" else f" --method {strategy.name}")
        bar = tqdm(total=total, initial=len(run), unit="gen" if strategy.name == "ga" else "it", desc=desc,
                   dynamic_ncols=True)
    t_run, compile0 = time.perf_counter(), evaluator.compile_s
    n_evals, session = 0, 0
    try:
        while len(run) < total and (stop_after is None or session < stop_after):
            session += 1
            t0 = time.perf_counter()
            candidates, state = strategy.ask(run.state)
            metrics, n_eval = evaluate_iteration(run, evaluator, candidates)
            state = strategy.tell(state, candidates, metrics["fitness"], metrics)
            run.add(candidates, metrics, n_eval, time.perf_counter() - t0, state)
            n_evals += n_eval
            if writes:
                save_iteration(run, out, total)
            row = run.history()[-1]
            if bar is not None:
                elapsed = time.perf_counter() - t_run
                bar.set_postfix(best=f"{row['best']:.4g}", diverged=row["n_diverged"],
                                evals_per_s=f"{n_evals / max(elapsed, 1e-9):.2f}")
                bar.update(1)
            if callback is not None and callback(run, row) is True:
                break  # the caller has enough: stop here, resumably
    finally:
        if bar is not None:
            bar.close()
    run_s = time.perf_counter() - t_run - (evaluator.compile_s - compile0)  # compile reported apart
    if writes and session:  # a resume of a finished run leaves its files alone
        write_timing(out, {
            "method": strategy.name, "compile_s": evaluator.compile_s, "run_s": run_s, "evaluations": n_evals,
            "evaluations_per_s": n_evals / run_s if run_s > 0 else None, "devices": len(evaluator.devices),
            "processes": process_count(), "scenarios": scenarios.size if scenarios else 1,
            "device_kind": str(evaluator.devices[0].platform), "jax_version": jax.__version__,
            "jaxuw_version": __version__, "precision": cfg.sim.precision,
            "programs_compiled": evaluator.n_traces, "programs_loaded": evaluator.n_loaded})
    return Drive(run, evaluator.compile_s, run_s, n_evals, evaluator.n_traces, evaluator.n_loaded)

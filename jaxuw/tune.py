"""``jaxuw tune``: the GA loop around a compiled population evaluator, with checkpoint and resume.

Shape of a run (evosax-like: an explicit state, host-side operators, a compiled evaluator)::

    rng = numpy.random.default_rng(seed)
    population = random_valid(rng, P)                    # generation 0
    for g in 0 .. G-1:
        if g > 0: population = next_population(rng, …)  # selection, crossover, mutation, elitism
        fitness = evaluator(population)                   # one jit(vmap(rollout_metrics)) call
        checkpoint(state after g)                         # atomic; then the derived files

Only chromosomes never evaluated before are simulated (the elite and any repeated child come from
the run's cache). The evaluator is compiled ahead of time for a batch of ``P − 1`` chromosomes with
elitism (``P`` without), rounded up to a multiple of the number of devices the population is sharded
over (16 for the paper's P = 16 on 2 devices); with ``sim.adaptive_batch`` a generation with fewer new
chromosomes runs on a smaller compiled batch (sizes 2·devices·2^k, each compiled once, on first use).
The checkpoint is the single source of truth: ``history.csv``,
``best.json`` and ``population.npz`` are rewritten from it, so a run killed at any moment (even
between two files) and resumed ends with the same files as an uninterrupted run.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import os
import time
from typing import Any, Callable, Dict, List, Optional

import jax
import numpy as np

from jaxuw import ga as GA
from jaxuw._version import __version__
from jaxuw.distributed import broadcast_bytes, is_leader, on_leader, process_count
from jaxuw.config import Config, ConfigError, to_dict, validate
from jaxuw.evaluator import PopulationEvaluator, local_devices
from jaxuw.io import atomic_savez, atomic_write_json, atomic_write_text
from jaxuw.params import Gains
from jaxuw.rundir import (  # noqa: F401  (RunWriteError, default_run_dir: importable from here as before)
    CHECKPOINT, RunWriteError, check_run_dir, check_scenarios, default_run_dir, open_run_dir, write_timing,
)
from jaxuw.scenarios import ScenarioSet
from jaxuw.simulate import metrics_dict

HISTORY_COLUMNS = ("generation", "best", "mean", "worst", "n_diverged", "n_evaluated", "wall_s")


# ------------------------------------------------------------------------------------ state
@dataclasses.dataclass
class GenerationReport:
    """What the per-generation callback receives."""

    generation: int
    best_fitness: float
    best_gains: Dict[str, float]
    mean: float
    worst: float
    n_diverged: int
    n_evaluated: int
    wall_s: float
    population: np.ndarray
    fitness: np.ndarray


@dataclasses.dataclass
class TuneResult:
    """Outcome of :func:`tune`.

    ``history`` rows are dicts with the columns of ``history.csv``; ``populations`` (G, P, L) and
    ``fitnesses`` (G, P) hold every generation; ``compile_s``/``run_s`` are wall times (s).
    """

    best_gains: Gains
    best_fitness: float
    best_chromosome: str
    best_generation: int
    best_metrics: Dict[str, Any]
    history: List[Dict[str, Any]]
    populations: np.ndarray
    fitnesses: np.ndarray
    config: Config
    out: Optional[str]
    compile_s: float = 0.0
    run_s: float = 0.0
    n_evaluations: int = 0
    n_traces: int = 0
    complete: bool = True


class GARun:
    """The run's complete state: everything else (best, cache, history) is derived from it."""

    def __init__(self, cfg: Config, scenarios: Optional[ScenarioSet] = None):
        self.cfg, self.scenarios = cfg, scenarios
        self.rng = np.random.default_rng(cfg.ga.seed)
        self.pops: List[np.ndarray] = []
        self.metrics: List[Dict[str, np.ndarray]] = []
        self.n_evaluated: List[int] = []
        self.wall: List[float] = []
        self.cache: Dict[bytes, Dict[str, Any]] = {}

    # --- derived quantities
    def best(self):
        """(generation, index) of the first chromosome with the lowest fitness so far."""
        where = (0, int(np.argmin(self.metrics[0]["fitness"])))
        for g, m in enumerate(self.metrics):
            i = int(np.argmin(m["fitness"]))
            if m["fitness"][i] < self.metrics[where[0]]["fitness"][where[1]]:
                where = (g, i)
        return where

    def history(self) -> List[Dict[str, Any]]:
        rows, best = [], np.inf
        for g, m in enumerate(self.metrics):
            fit = m["fitness"]
            ok = np.isfinite(fit)
            best = min(best, float(fit.min()))
            rows.append(dict(generation=g, best=best,
                             mean=float(fit[ok].mean()) if ok.any() else float("inf"),
                             worst=float(fit[ok].max()) if ok.any() else float("inf"),
                             n_diverged=int((~ok).sum()), n_evaluated=self.n_evaluated[g], wall_s=self.wall[g]))
        return rows

    def add(self, pop, metrics, n_eval, wall):
        self.pops.append(pop)
        self.metrics.append(metrics)
        self.n_evaluated.append(n_eval)
        self.wall.append(wall)
        for i, c in enumerate(pop):
            self.cache.setdefault(c.tobytes(), {k: v[i] for k, v in metrics.items()})

    # --- checkpoint
    def save(self, path):
        keys = self.metrics[0].keys()
        atomic_savez(
            path,
            populations=np.stack(self.pops),
            n_evaluated=np.asarray(self.n_evaluated),
            wall_s=np.asarray(self.wall),
            rng_state=np.asarray(json.dumps(self.rng.bit_generator.state)),
            config=np.asarray(json.dumps(to_dict(self.cfg))),
            scenarios=np.asarray(self.scenarios.fingerprint() if self.scenarios else ""),
            **{f"metric_{k}": np.stack([m[k] for m in self.metrics]) for k in keys},
        )

    @classmethod
    def load(cls, path, cfg: Config, scenarios: Optional[ScenarioSet] = None) -> "GARun":
        run = cls(cfg, scenarios)
        with np.load(path) as z:
            run.rng.bit_generator.state = json.loads(str(z["rng_state"]))
            keys = [k[7:] for k in z.files if k.startswith("metric_")]
            for g in range(len(z["populations"])):
                run.add(z["populations"][g], {k: z[f"metric_{k}"][g] for k in keys},
                        int(z["n_evaluated"][g]), float(z["wall_s"][g]))
        return run

def best_record(run: GARun) -> Dict[str, Any]:
    g, i = run.best()
    chrom = run.pops[g][i]
    genes = GA.decode(chrom, GA.coding(run.cfg.ga, len(run.cfg.plant.m_dry)))
    gains = GA.genes_to_gains(genes, run.cfg.ga)
    m = {k: v[i] for k, v in run.metrics[g].items()}
    return {"gains": Gains.as_dict(gains),
            "fitness": float(m["fitness"]), "chromosome": GA.to_bitstring(chrom),
            "genes": [int(v) for v in genes], "generation": g, "metrics": metrics_dict(m),
            **({"scenarios": _scenario_json(run.scenarios, m)} if run.scenarios else {})}


def _scenario_json(sc: ScenarioSet, m) -> Dict[str, Any]:
    """best.json's robust part: the aggregate and the fitness in every scenario."""
    return {"count": sc.size, "aggregate": sc.aggregate, "names": list(sc.names),
            "fitness": [float(v) for v in m["scenario_fitness"]],
            "diverged": [bool(v) for v in m["scenario_diverged"]]}


def history_csv(rows, columns=HISTORY_COLUMNS) -> str:
    """Rows (dicts) as CSV text; floats by ``repr`` so that they read back exactly."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([repr(r[c]) if isinstance(r[c], float) else r[c] for c in columns])
    return buf.getvalue()


def _write_outputs(run: GARun, out: str) -> None:
    """Derived files, each atomic, rewritten from the run state."""
    atomic_write_text(os.path.join(out, "history.csv"), history_csv(run.history()))
    atomic_write_json(os.path.join(out, "best.json"), best_record(run))
    keys = run.metrics[0].keys()
    atomic_savez(os.path.join(out, "population.npz"), chromosomes=np.stack(run.pops),
                 genes=GA.decode(np.stack(run.pops), GA.coding(run.cfg.ga, len(run.cfg.plant.m_dry))),
                 **{k: np.stack([m[k] for m in run.metrics]) for k in keys})


# ------------------------------------------------------------------------------------ the loop
def pending_chromosomes(run: GARun, pop: np.ndarray) -> List[np.ndarray]:
    """The chromosomes of ``pop`` not in the run's cache, each unique one once, in order."""
    pending, seen = [], set()
    for c in pop:
        key = c.tobytes()
        if key not in run.cache and key not in seen:
            seen.add(key)
            pending.append(c)
    return pending


def assemble_metrics(run: GARun, pop: np.ndarray, pending: List[np.ndarray], fresh: Dict[str, np.ndarray]):
    """The generation's metrics: ``fresh`` (rows of ``pending``) for new chromosomes, the cache for the rest."""
    new = {c.tobytes(): {k: v[j] for k, v in fresh.items()} for j, c in enumerate(pending)}
    rows = [run.cache.get(c.tobytes()) or new[c.tobytes()] for c in pop]
    return {k: np.stack([r[k] for r in rows]) for k in rows[0]}


def _evaluate_generation(run: GARun, evaluator: PopulationEvaluator, pop: np.ndarray):
    """Simulate only the chromosomes not in the cache (each unique one once)."""
    pending = pending_chromosomes(run, pop)
    fresh = evaluator(np.stack(pending)) if pending else {}
    return assemble_metrics(run, pop, pending, fresh), len(pending)


def check_tunable(cfg: Config) -> None:
    """Checks of a tune configuration beyond :func:`validate` (host side, before anything is written)."""
    if cfg.controller.kind != "nn-do":
        raise ConfigError(f"controller.kind: tune tunes the seven gains of nn-do (got {cfg.controller.kind!r})")
    local_devices(cfg.sim)


def load_checkpoint(ck: str, cfg: Config, scenarios=None) -> "GARun":
    try:
        return GARun.load(ck, cfg, scenarios)
    except (OSError, ValueError, KeyError) as exc:
        raise ConfigError(f"--resume: cannot read {ck!r} ({type(exc).__name__}: {exc})") from None


def save_generation(run: "GARun", out: str, generations: int, resume_dir: Optional[str] = None) -> None:
    """Checkpoint first (atomic), then the derived files; an OSError becomes one RunWriteError line
    (naming ``jaxuw tune --resume resume_dir``, default ``out``)."""
    ck = os.path.join(out, CHECKPOINT)
    for path, write, kept in ((ck, lambda: run.save(ck), len(run.pops) - 1),
                              (out, lambda: _write_outputs(run, out), len(run.pops))):
        try:
            write()
        except OSError as exc:
            where = getattr(exc, "filename", None) or path
            raise RunWriteError(f"cannot write {where} ({exc.strerror or exc}); {ck} holds {kept} of {generations} "
                                f"generations: free space, then continue with: jaxuw tune --resume {resume_dir or out}") from None


def tune(config: Optional[Config] = None, *, out: Optional[str] = None, resume: bool = False,
         callback: Optional[Callable[[GenerationReport], Any]] = None, progress: bool = False,
         stop_after: Optional[int] = None, scenarios: Optional[ScenarioSet] = None) -> TuneResult:
    """Run the paper's GA on ``config`` (default: the paper's settings, docs/MODEL.md §5).

    ``out``: run directory (``config.toml``, ``best.json``, ``history.csv``, ``population.npz``,
    ``checkpoint.npz``, ``timing.json``), written atomically after every generation; ``None`` keeps
    everything in memory. ``resume=True`` continues the run in ``out`` (same configuration only).
    ``callback(report)`` is called after every generation with a :class:`GenerationReport`; if it
    returns ``True`` the run stops there (like ``stop_after``: resumable).
    ``stop_after=k`` evaluates at most ``k`` generations in this call and returns
    (``TuneResult.complete`` False if generations remain): a later ``resume=True`` call continues
    exactly where it stopped (e.g. a chain of time-limited cluster jobs).

    ``scenarios`` (a :class:`~jaxuw.scenarios.ScenarioSet`): robust tuning — every chromosome is
    simulated on every scenario (population × scenarios in one compiled call) and its fitness is
    the set's aggregate (worst, mean or a quantile; ``+inf`` if it diverges in any scenario). The
    run directory then also holds ``scenarios.toml``, and a resume must use the same set.

    In a multi-process run (:mod:`jaxuw.distributed`) every process calls ``tune`` with the same
    arguments; process 0 alone reads and writes ``out``, and every process returns the same result.
    """
    cfg = config or Config()
    validate(cfg)
    check_tunable(cfg)  # reported before anything is written
    if stop_after is not None and stop_after < 1:
        raise ConfigError(f"--stop-after: must be an integer >= 1 (got {stop_after})")
    writes = out is not None and is_leader()

    def prepare_run_dir():  # process 0 only; a ConfigError reaches every process
        if out is None:
            return None
        ck = check_run_dir(out, resume, cfg)
        check_scenarios(ck, scenarios)
        if ck and process_count() > 1:
            load_checkpoint(ck, cfg, scenarios)  # a damaged checkpoint is reported to every process
        lock[0] = open_run_dir(out, cfg, scenarios)  # held until this call returns
        return ck

    lock = [None]
    try:
        return _tune(cfg, out, resume, progress, callback, stop_after, scenarios, writes, lock, prepare_run_dir)
    finally:
        if lock[0] is not None:
            lock[0].release()


def _tune(cfg, out, resume, progress, callback, stop_after, scenarios, writes, lock, prepare_run_dir) -> TuneResult:
    ga = cfg.ga
    ck = on_leader(prepare_run_dir)
    if ck is None:
        run = GARun(cfg, scenarios)
    elif process_count() == 1:
        run = load_checkpoint(ck, cfg, scenarios)
    else:  # the checkpoint travels from process 0: no shared file system needed
        blob = broadcast_bytes(open(ck, "rb").read() if is_leader() else None)
        run = GARun.load(io.BytesIO(blob), cfg, scenarios)
    if writes and run.pops and (len(run.pops) < ga.generations or not os.path.exists(os.path.join(out, "best.json"))):
        _write_outputs(run, out)  # derived files of a run killed between its checkpoint and them

    evaluator = PopulationEvaluator(cfg, batch=ga.population - 1 if ga.elitism else ga.population,
                                    scenarios=scenarios)
    bar = None
    if progress and is_leader():
        from tqdm.auto import tqdm

        bar = tqdm(total=ga.generations, initial=len(run.pops), unit="gen", desc="jaxuw tune", dynamic_ncols=True)
    t_run, compile0 = time.perf_counter(), evaluator.compile_s
    n_evals, session_gens = 0, 0
    try:
        # generation 0 draws its population from the seed before anything else
        genes_per = GA.n_genes(len(cfg.plant.m_dry))
        code = GA.coding(ga, len(cfg.plant.m_dry))
        pop = GA.random_valid(run.rng, ga.population, code, genes_per) if not run.pops else None
        while len(run.pops) < ga.generations and (stop_after is None or session_gens < stop_after):
            session_gens += 1
            t0 = time.perf_counter()
            if run.pops:
                g, i = run.best()
                pop = GA.next_population(run.rng, run.pops[-1], run.metrics[-1]["fitness"], run.pops[g][i], ga, code)
            metrics, n_eval = _evaluate_generation(run, evaluator, pop)
            run.add(pop, metrics, n_eval, time.perf_counter() - t0)
            n_evals += n_eval
            if writes:
                save_generation(run, out, ga.generations)
            row = run.history()[-1]
            if bar is not None:
                elapsed = time.perf_counter() - t_run
                bar.set_postfix(best=f"{row['best']:.4g}", diverged=row["n_diverged"],
                                evals_per_s=f"{n_evals / max(elapsed, 1e-9):.2f}")
                bar.update(1)
            if callback is not None:
                stop = callback(GenerationReport(row["generation"], row["best"], best_record(run)["gains"],
                                                 row["mean"], row["worst"], row["n_diverged"], n_eval, row["wall_s"],
                                                 pop, metrics["fitness"]))
                if stop is True:  # the caller has enough: stop here, resumably
                    break
    finally:
        if bar is not None:
            bar.close()
    run_s = time.perf_counter() - t_run - (evaluator.compile_s - compile0)  # compile reported apart
    if writes and session_gens:  # a resume of a finished run leaves its files alone
        write_timing(out, {
            "compile_s": evaluator.compile_s, "run_s": run_s, "evaluations": n_evals,
            "evaluations_per_s": n_evals / run_s if run_s > 0 else None, "devices": len(evaluator.devices), "processes": process_count(),
            "scenarios": scenarios.size if scenarios else 1,
            "device_kind": str(evaluator.devices[0].platform), "jax_version": jax.__version__,
            "jaxuw_version": __version__, "precision": cfg.sim.precision})
    return result_of(run, cfg, out, evaluator.compile_s, run_s, n_evals, evaluator.n_traces)


def result_of(run: GARun, cfg: Config, out: Optional[str], compile_s: float, run_s: float, n_evals: int,
              n_traces: int) -> TuneResult:
    """The :class:`TuneResult` of a run's state."""
    best = best_record(run)
    return TuneResult(
        best_gains=Gains.from_dict(best["gains"]), best_fitness=best["fitness"], best_chromosome=best["chromosome"],
        best_generation=best["generation"], best_metrics=best["metrics"], history=run.history(),
        populations=np.stack(run.pops), fitnesses=np.stack([m["fitness"] for m in run.metrics]), config=cfg,
        out=out, compile_s=compile_s, run_s=run_s, n_evaluations=n_evals, n_traces=n_traces,
        complete=len(run.pops) >= cfg.ga.generations)

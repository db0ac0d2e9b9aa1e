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
chromosomes runs on a smaller compiled batch (sizes devices·2^k, each compiled once, on first use).
The checkpoint is the single source of truth: ``history.csv``,
``best.json`` and ``population.npz`` are rewritten from it, so a run killed at any moment (even
between two files) and resumed ends with the same files as an uninterrupted run.
"""

from __future__ import annotations

import csv
import dataclasses
import datetime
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
from jaxuw.config import Config, ConfigError, config_diff, dumps_toml, from_dict, load_toml, to_dict, validate
from jaxuw.io import LockedError, RunLock, atomic_savez, atomic_write_json, atomic_write_text
from jaxuw.params import Gains
from jaxuw.rollout import rollout_metrics
from jaxuw.scenarios import ScenarioSet, aggregate
from jaxuw.simulate import as_arrays, dtype_of, metrics_dict, precision_context, uniform_fallback

CHECKPOINT = "checkpoint.npz"
LOCK = ".jaxuw.lock"
#: what a run directory may hold when ``--resume`` restarts it from generation 0 (no checkpoint yet)
RESTARTABLE = {"config.toml", "scenarios.toml", LOCK}
HISTORY_COLUMNS = ("generation", "best", "mean", "worst", "n_diverged", "n_evaluated", "wall_s")


# ------------------------------------------------------------------------------------ evaluator
def local_devices(sim) -> list:
    """The devices a population is sharded over: the first ``sim.devices`` local ones (0: all).

    In a multi-process run (:mod:`jaxuw.distributed`) the first ``sim.devices`` of *every*
    process, ordered by process: the mesh spans all of them."""
    devs = jax.local_devices()
    if sim.devices > len(devs):
        raise ConfigError(f"sim.devices: must be in [0, {len(devs)}] on this machine (got {sim.devices})")
    if jax.process_count() == 1:
        return devs[: sim.devices or len(devs)]
    per_process: Dict[int, list] = {}
    for d in jax.devices():
        per_process.setdefault(d.process_index, []).append(d)
    return [d for p in sorted(per_process) for d in per_process[p][: sim.devices or len(per_process[p])]]


class PopulationEvaluator:
    """Fitness of a batch of chromosomes in one compiled ``jit(vmap(rollout_metrics))`` call.

    Compiled ahead of time for ``batch`` chromosomes rounded up to a multiple of the number of
    devices ``nd`` (the population axis is sharded over them with a ``NamedSharding``; padding slots
    repeat a real chromosome and their results are dropped).

    With ``sim.adaptive_batch`` (default) a call with fewer chromosomes runs on the smallest of the
    sizes ``nd, 2nd, 4nd, …, batch`` that holds them, each compiled on first use: late GA
    generations have only a few new chromosomes, and a batch of 8 costs 0.6× a batch of 16 per step
    on this 2-core CPU (NOTES.md). Different batch sizes are different XLA programs, so a
    chromosome's fitness may differ in the 8th digit between them (tested within 1e-6).

    Under ``sim.policy = "multirate"`` a member that diverges is simulated again on the uniform grid
    (a second program, compiled on first need) and that result counts: the 0.5-ms coarse steps sit
    near RK4's stability bound at the GA box's stiffest corners and past it for lighter plants, and a
    numerical blow-up must never be scored as a bad controller (``n_fallback`` counts them).

    ``n_traces`` counts how many times the rollout was traced (once per batch size used);
    ``compile_s`` is the total tracing + XLA compilation time.
    """

    def __init__(self, cfg: Config, batch: int, scenarios: Optional[ScenarioSet] = None):
        from jax.sharding import Mesh, NamedSharding, PartitionSpec

        self.cfg, self.n_traces, self.n_calls, self.compile_s = cfg, 0, 0, 0.0
        self.scenarios = scenarios
        self._fallback: Optional["PopulationEvaluator"] = None
        self.n_fallback = 0  # rollouts re-simulated on the uniform grid after diverging under multirate
        ctrl, sim = cfg.controller, cfg.sim
        self.devices = local_devices(sim)
        nd = len(self.devices)
        self.batch = -(-batch // nd) * nd
        self.sizes = [self.batch]
        if sim.adaptive_batch:
            self.sizes = sorted({nd * 2 ** k for k in range(64) if nd * 2 ** k < self.batch} | {self.batch})
        mesh = Mesh(np.array(self.devices), ("population",))
        self._sharded = NamedSharding(mesh, PartitionSpec("population"))
        replicated = NamedSharding(mesh, PartitionSpec())

        def population_metrics(gains, plant, task):
            self.n_traces += 1
            one = lambda g, p, t: rollout_metrics(g, p, t, ctrl, sim)  # noqa: E731
            if scenarios is not None:  # population × scenarios: (B, S) rollouts in one call
                per_scenario = jax.vmap(one, in_axes=(None, 0, 0))
                return jax.vmap(per_scenario, in_axes=(0, None, None))(gains, plant, task)
            return jax.vmap(one, in_axes=(0, None, None))(gains, plant, task)

        with precision_context(sim):
            dt = dtype_of(sim)
            if scenarios is None:
                plant, task = as_arrays(cfg.plant, dt), as_arrays(cfg.task, dt)
            else:
                plant, task = scenarios.stacked(dt)
            self._plant = _global(plant, replicated)
            self._task = _global(task, replicated)
            self._fn = jax.jit(population_metrics, in_shardings=(self._sharded, replicated, replicated),
                               out_shardings=self._sharded)
        self._compiled: Dict[int, Any] = {}
        self._program(self.batch)  # the full size now: a problem shows before the run starts

    def _program(self, size: int):
        if size not in self._compiled:
            t0 = time.perf_counter()
            with precision_context(self.cfg.sim):
                genes = np.ones((size, GA.n_genes(len(self.cfg.plant.m_dry))))
                example = self._gains(GA.genes_to_gains(genes, self.cfg.ga))
                self._compiled[size] = self._fn.lower(example, self._plant, self._task).compile()
            self.compile_s += time.perf_counter() - t0
        return self._compiled[size]

    def _gains(self, gains):
        cast = jax.tree_util.tree_map(lambda a: np.asarray(a, dtype_of(self.cfg.sim)), gains)
        return _global(cast, self._sharded)

    def __call__(self, chroms: np.ndarray) -> Dict[str, np.ndarray]:
        """Metrics of ``chroms`` (m, L): fitness (m,), diverged (m,), max_abs_e1/ftilde (m, n);
        with scenarios also ``scenario_fitness`` (m, S) (see :meth:`of_gains`)."""
        code = GA.coding(self.cfg.ga, len(self.cfg.plant.m_dry))
        return self.of_gains(GA.genes_to_gains(GA.decode(chroms, code), self.cfg.ga))

    def of_gains(self, gains: Gains) -> Dict[str, np.ndarray]:
        """Metrics of a batch of gain sets (host arrays with a leading axis m, any values).

        With a scenario set: ``fitness`` is the set's aggregate (``+inf`` if any scenario
        diverged), ``diverged`` any, ``max_abs_e1``/``max_abs_ftilde`` the worst over scenarios,
        and ``scenario_fitness``/``scenario_diverged`` (m, S) the per-scenario values.
        """
        gains = jax.tree_util.tree_map(np.asarray, gains)
        res = self._raw(gains)
        bad = res["diverged"] if res["diverged"].ndim == 1 else res["diverged"].any(axis=1)
        res = uniform_fallback(self.cfg, gains, res, bad, self._uniform_raw)
        if self.scenarios is None:
            return res
        return {"fitness": aggregate(res["fitness"], res["diverged"], self.scenarios.aggregate),
                "diverged": res["diverged"].any(axis=1),
                "max_abs_e1": res["max_abs_e1"].max(axis=1), "max_abs_ftilde": res["max_abs_ftilde"].max(axis=1),
                "scenario_fitness": res["fitness"], "scenario_diverged": res["diverged"]}

    def _uniform_raw(self, gains: Gains, uniform_cfg: Config) -> Dict[str, np.ndarray]:
        """Per-rollout metrics on the uniform grid (the stability fallback's evaluator, compiled on
        first need; its compile time and traces count as this evaluator's)."""
        if self._fallback is None:
            self._fallback = PopulationEvaluator(uniform_cfg, self.batch, self.scenarios)
        compile0, traces0 = self._fallback.compile_s, self._fallback.n_traces
        out = self._fallback._raw(gains)
        self.compile_s += self._fallback.compile_s - compile0
        self.n_traces += self._fallback.n_traces - traces0
        self.n_fallback += len(gains.K1)
        return out

    def _raw(self, gains: Gains) -> Dict[str, np.ndarray]:
        """The compiled calls on ``gains`` in chunks of at most ``batch``: per-rollout metrics."""
        m = len(gains.K1)
        parts = []
        for lo in range(0, m, self.batch):
            chunk = jax.tree_util.tree_map(lambda a: a[lo:lo + self.batch], gains)
            n = len(chunk.K1)
            size = next(s for s in self.sizes if s >= n)
            program = self._program(size)
            pad = size - n
            if pad:
                chunk = jax.tree_util.tree_map(lambda a: np.concatenate([a, np.repeat(a[:1], pad, axis=0)]), chunk)
            with precision_context(self.cfg.sim):
                out = program(self._gains(chunk), self._plant, self._task)
                parts.append({k: _gather(v)[:n] for k, v in out._asdict().items()})
            self.n_calls += 1
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def _global(tree, sharding):
    """Host arrays (the same on every process) as global arrays laid out by ``sharding``; each
    process fills only its addressable shards (``jax.make_array_from_callback``)."""
    return jax.tree_util.tree_map(
        lambda a: jax.make_array_from_callback(np.shape(a), sharding, lambda idx: np.asarray(a)[idx]), tree)


def _gather(x) -> np.ndarray:
    """A (possibly multi-process) global array as one host array, on every process."""
    if jax.process_count() == 1:
        return np.asarray(x)
    from jax.experimental import multihost_utils

    return np.asarray(multihost_utils.process_allgather(x, tiled=True))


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


class _Run:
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
    def load(cls, path, cfg: Config, scenarios: Optional[ScenarioSet] = None) -> "_Run":
        run = cls(cfg, scenarios)
        with np.load(path) as z:
            run.rng.bit_generator.state = json.loads(str(z["rng_state"]))
            keys = [k[7:] for k in z.files if k.startswith("metric_")]
            for g in range(len(z["populations"])):
                run.add(z["populations"][g], {k: z[f"metric_{k}"][g] for k in keys},
                        int(z["n_evaluated"][g]), float(z["wall_s"][g]))
        return run

def _best_json(run: _Run) -> Dict[str, Any]:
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


def _write_outputs(run: _Run, out: str) -> None:
    """Derived files, each atomic, rewritten from the run state."""
    atomic_write_text(os.path.join(out, "history.csv"), history_csv(run.history()))
    atomic_write_json(os.path.join(out, "best.json"), _best_json(run))
    keys = run.metrics[0].keys()
    atomic_savez(os.path.join(out, "population.npz"), chromosomes=np.stack(run.pops),
                 genes=GA.decode(np.stack(run.pops), GA.coding(run.cfg.ga, len(run.cfg.plant.m_dry))),
                 **{k: np.stack([m[k] for m in run.metrics]) for k in keys})


# ------------------------------------------------------------------------------------ the loop
def _evaluate_generation(run: _Run, evaluator: PopulationEvaluator, pop: np.ndarray):
    """Simulate only the chromosomes not in the cache (each unique one once)."""
    pending, seen = [], set()
    for c in pop:
        key = c.tobytes()
        if key not in run.cache and key not in seen:
            seen.add(key)
            pending.append(c)
    fresh = evaluator(np.stack(pending)) if pending else {}
    new = {c.tobytes(): {k: v[j] for k, v in fresh.items()} for j, c in enumerate(pending)}
    rows = [run.cache.get(c.tobytes()) or new[c.tobytes()] for c in pop]
    return {k: np.stack([r[k] for r in rows]) for k in rows[0]}, len(pending)


def check_tunable(cfg: Config) -> None:
    """Checks of a tune configuration beyond :func:`validate` (host side, before anything is written)."""
    if cfg.controller.kind != "nn-do":
        raise ConfigError(f"controller.kind: tune tunes the seven gains of nn-do (got {cfg.controller.kind!r})")
    local_devices(cfg.sim)


def _load_checkpoint(ck: str, cfg: Config, scenarios=None) -> "_Run":
    try:
        return _Run.load(ck, cfg, scenarios)
    except (OSError, ValueError, KeyError) as exc:
        raise ConfigError(f"--resume: cannot read {ck!r} ({type(exc).__name__}: {exc})") from None


def _checkpoint_text(ck: str, name: str, default: Optional[str] = None) -> str:
    """One text field of a checkpoint (``default`` if absent; required if ``None``); a damaged file
    is one ConfigError line."""
    try:
        with np.load(ck) as z:
            return str(z[name]) if name in z.files or default is None else default
    except Exception as exc:
        raise ConfigError(f"--resume: cannot read {ck!r} ({type(exc).__name__}: {exc})") from None


def _saved_scenarios(ck: str) -> str:
    """The scenario fingerprint a checkpoint was written with ("" for the nominal scenario)."""
    return _checkpoint_text(ck, "scenarios", "")


def _saved_checkpoint_config(ck: str) -> Dict[str, Any]:
    text = _checkpoint_text(ck, "config")  # a damaged file: its own one-line error
    try:
        return json.loads(text)
    except ValueError as exc:
        raise ConfigError(f"--resume: cannot read {ck!r} (ValueError: {exc})") from None


class RunWriteError(ConfigError):
    """A run directory could not be written (disk full, permissions): one line naming the file, what
    the checkpoint still holds and how to continue."""


def _save_generation(run: "_Run", out: str, generations: int) -> None:
    """Checkpoint first (atomic), then the derived files; an OSError becomes one RunWriteError line."""
    ck = os.path.join(out, CHECKPOINT)
    for path, write, kept in ((ck, lambda: run.save(ck), len(run.pops) - 1),
                              (out, lambda: _write_outputs(run, out), len(run.pops))):
        try:
            write()
        except OSError as exc:
            where = getattr(exc, "filename", None) or path
            raise RunWriteError(f"cannot write {where} ({exc.strerror or exc}); {ck} holds {kept} of {generations} "
                                f"generations: free space, then continue with: jaxuw tune --resume {out}") from None


def _lock(out: str) -> RunLock:
    try:
        return RunLock(os.path.join(out, LOCK)).acquire()
    except LockedError as exc:
        raise ConfigError(f"--resume: {out!r} is {exc}; wait for it to finish or stop it") from None


def _clean_stale_temporaries(out: str) -> None:
    """Remove temp files a killed run left behind (an atomic write interrupted before its rename)."""
    for name in os.listdir(out):
        if name.startswith(".") and name.endswith(".tmp"):
            os.unlink(os.path.join(out, name))


def check_run_dir(out: str, resume: bool, cfg: Config) -> Optional[str]:
    """Validate the run directory against ``resume``; returns the checkpoint path to load, if any."""
    ck = os.path.join(out, CHECKPOINT)
    if not resume:
        if os.path.exists(out) and not os.path.isdir(out):
            raise ConfigError(f"--out: {out!r} exists and is not a directory")
        if os.path.isdir(out) and os.listdir(out):
            raise ConfigError(f"--out: {out!r} is not empty (use --resume to continue a run there)")
        return None
    if not os.path.isdir(out):
        raise ConfigError(f"--resume: no run directory {out!r}")
    saved = None
    if not os.path.exists(ck):
        others = sorted(set(os.listdir(out)) - RESTARTABLE)
        if os.path.exists(os.path.join(out, "config.toml")) and others:
            raise ConfigError(f"--resume: {out!r} has no {CHECKPOINT} but holds {', '.join(others)}: resuming would "
                              "restart the run and overwrite them (move them away, or tune into a new --out)")
    if os.path.exists(ck):
        saved = _saved_checkpoint_config(ck)
    elif os.path.exists(os.path.join(out, "config.toml")):
        saved = load_toml(os.path.join(out, "config.toml"), "--resume")
    else:
        raise ConfigError(f"--resume: {out!r} holds no jaxuw run (no config.toml or {CHECKPOINT})")
    if isinstance(saved.get("sim"), dict) and "policy" not in saved["sim"]:
        # written before the step-size policy existed: that run integrated on the uniform grid, so a
        # resume must say --set sim.policy=uniform rather than silently switch the integration
        saved["sim"]["policy"] = "uniform"
    try:  # fields added since the run was written take their defaults
        saved = to_dict(from_dict(saved))
    except ConfigError:
        pass
    diff = config_diff(saved, to_dict(cfg))
    if diff:
        raise ConfigError(f"--resume: the configuration differs from the run's: {'; '.join(diff)}")
    return ck if os.path.exists(ck) else None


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
        if ck:
            saved = _saved_scenarios(ck)
            if saved != (scenarios.fingerprint() if scenarios else ""):
                raise ConfigError("--scenarios: the scenario set (or --aggregate) differs from the run's "
                                  f"({'none' if not saved else json.loads(saved)['aggregate'] + ' over its set'})")
        if ck and process_count() > 1:
            _load_checkpoint(ck, cfg, scenarios)  # a damaged checkpoint is reported to every process
        os.makedirs(out, exist_ok=True)
        lock[0] = _lock(out)  # held until this call returns; a second run on the directory exits 2
        _clean_stale_temporaries(out)
        if not os.path.exists(os.path.join(out, "config.toml")):
            atomic_write_text(os.path.join(out, "config.toml"), dumps_toml(to_dict(cfg)))
        if scenarios is not None and not os.path.exists(os.path.join(out, "scenarios.toml")):
            atomic_write_text(os.path.join(out, "scenarios.toml"), scenarios.to_toml())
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
        run = _Run(cfg, scenarios)
    elif process_count() == 1:
        run = _load_checkpoint(ck, cfg, scenarios)
    else:  # the checkpoint travels from process 0: no shared file system needed
        blob = broadcast_bytes(open(ck, "rb").read() if is_leader() else None)
        run = _Run.load(io.BytesIO(blob), cfg, scenarios)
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
                _save_generation(run, out, ga.generations)
            row = run.history()[-1]
            if bar is not None:
                elapsed = time.perf_counter() - t_run
                bar.set_postfix(best=f"{row['best']:.4g}", diverged=row["n_diverged"],
                                evals_per_s=f"{n_evals / max(elapsed, 1e-9):.2f}")
                bar.update(1)
            if callback is not None:
                stop = callback(GenerationReport(row["generation"], row["best"], _best_json(run)["gains"],
                                                 row["mean"], row["worst"], row["n_diverged"], n_eval, row["wall_s"],
                                                 pop, metrics["fitness"]))
                if stop is True:  # the caller has enough: stop here, resumably
                    break
    finally:
        if bar is not None:
            bar.close()
    run_s = time.perf_counter() - t_run - (evaluator.compile_s - compile0)  # compile reported apart
    best = _best_json(run)
    if writes and session_gens:  # a resume of a finished run leaves its files alone
        _write_timing(out, {
            "compile_s": evaluator.compile_s, "run_s": run_s, "evaluations": n_evals,
            "evaluations_per_s": n_evals / run_s if run_s > 0 else None, "devices": len(evaluator.devices), "processes": process_count(),
            "scenarios": scenarios.size if scenarios else 1,
            "device_kind": str(evaluator.devices[0].platform), "jax_version": jax.__version__,
            "jaxuw_version": __version__, "precision": cfg.sim.precision})
    return TuneResult(
        best_gains=Gains.from_dict(best["gains"]), best_fitness=best["fitness"], best_chromosome=best["chromosome"],
        best_generation=best["generation"], best_metrics=best["metrics"], history=run.history(),
        populations=np.stack(run.pops), fitnesses=np.stack([m["fitness"] for m in run.metrics]), config=cfg,
        out=out, compile_s=evaluator.compile_s, run_s=run_s, n_evaluations=n_evals, n_traces=evaluator.n_traces,
        complete=len(run.pops) >= ga.generations)


def _write_timing(out: str, session: Dict[str, Any]) -> None:
    """``timing.json``: this session's timings at the top level, earlier sessions (resumes) kept."""
    path = os.path.join(out, "timing.json")
    previous = []
    if os.path.exists(path):
        try:
            with open(path) as fh:
                old = json.load(fh)
            previous = old.pop("previous_sessions", []) + [old]
        except (OSError, ValueError):
            previous = []
    try:
        atomic_write_json(path, {**session, "previous_sessions": previous})
    except OSError as exc:
        raise RunWriteError(f"cannot write {path} ({exc.strerror or exc}); the checkpoint and results in {out} are "
                            "complete, only this session's timings are lost") from None


# ------------------------------------------------------------------------------------ run directories
def default_run_dir(root: str = "runs", prefix: str = "tune") -> str:
    """A fresh ``runs/<prefix>-YYYYmmdd-HHMMSS`` (suffixed -2, -3, … if taken)."""
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    path, k = os.path.join(root, f"{prefix}-{stamp}"), 1
    while os.path.exists(path):
        k += 1
        path = os.path.join(root, f"{prefix}-{stamp}-{k}")
    return path

"""The one batch evaluator: metrics of a batch of gain sets in compiled, sharded ``jit(vmap(…))`` calls.

The population axis is sharded over ``evaluator.devices`` local devices (over every process's in a
multi-process run); the programs are compiled ahead of time. With ``evaluator.adaptive_batch`` a GA
generation's new chromosomes run on programs of a few sizes (``evaluator.call_sizes``): on a CPU 2, 3 and 4
per device, a larger generation split into several calls; elsewhere the smallest devices·2^k that holds
them. Members that diverge under the multirate policy are simulated again on the uniform grid (stability
fallback). It takes gains (a :class:`~jaxuw.config.params.Gains` batch); a tuner decodes its candidates
before. ``program="surrogate"`` evaluates the gradient tuner's smooth surrogate instead
(:mod:`jaxuw.sim.gradient`): its value, the metrics and its gradient with respect to the gains.
Used by every tuner, :func:`evaluate` (``jaxuw.evaluate``), the conditioning measure and the
benchmarks.
"""

from __future__ import annotations

import json
import time
from collections import OrderedDict
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import jax
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from jaxuw.config import Config, ConfigError, to_dict, validate
from jaxuw.config.params import Gains
from jaxuw.config.settings import EvaluatorSettings
from jaxuw.run import compile_cache, xla_setup
from jaxuw.sim.gradient import rollout_surrogate
from jaxuw.sim.metrics import Objectives
from jaxuw.sim.rollout import rollout_metrics
from jaxuw.sim.scenarios import ScenarioSet, aggregate
from jaxuw.sim.simulate import as_arrays, dtype_of, precision_context, uniform_fallback

#: ``evaluator.call_sizes = "split"``: the chromosomes per device of the compiled programs
SPLIT_PER_DEVICE = (2, 3, 4)
#: the cost of one call beyond its chromosomes, in chromosomes, with which :func:`call_plan` weighs
#: fewer calls against fewer padded slots (a 60-s GA call on the 2-core CPU VMs of docs/performance.md:
#: ≈ 0 on one, ≈ 1.3 on another)
CALL_OVERHEAD = 1.0


def call_plan(n: int, sizes) -> list:
    """The program sizes, largest first, of the calls that evaluate ``n`` chromosomes when several calls
    may share them: the plan with the least Σ (size + :data:`CALL_OVERHEAD`), on ties the fewest calls.

    >>> call_plan(9, (4, 6, 8)), call_plan(16, (4, 6, 8)), call_plan(3, (4, 6, 8))
    ([6, 4], [8, 8], [4])
    """
    cost, last = [(0.0, 0)], [0]  # for m chromosomes: (Σ (size + overhead), calls), the last call's size
    for m in range(1, n + 1):
        c, s = min(
            ((cost[max(0, m - s)][0] + s + CALL_OVERHEAD, cost[max(0, m - s)][1] + 1), s) for s in sizes
        )
        cost.append(c)
        last.append(s)
    plan = []
    while n > 0:
        plan.append(last[n])
        n -= last[n]
    return sorted(plan, reverse=True)


def local_devices(settings: EvaluatorSettings) -> list:
    """The devices a population is sharded over: the first ``settings.devices`` local ones (0: all).

    In a multi-process run (:mod:`jaxuw.run.distributed`) the first ``settings.devices`` of *every*
    process, ordered by process: the mesh spans all of them."""
    devs = jax.local_devices()
    n = settings.devices
    if n > len(devs):
        raise ConfigError(f"evaluator.devices: must be in [0, {len(devs)}] on this machine (got {n})")
    if jax.process_count() == 1:
        return devs[: n or len(devs)]
    per_process: dict[int, list] = {}
    for d in jax.devices():
        per_process.setdefault(d.process_index, []).append(d)
    return [d for p in sorted(per_process) for d in per_process[p][: n or len(per_process[p])]]


#: the p of the gradient surrogate's p-means (``program="surrogate"``)
SURROGATE_P = 8.0
PROGRAMS = ("metrics", "surrogate")


def batch_size(gains: Gains) -> int:
    """The number of gain sets in a batch (the leading axis of its leaves)."""
    return len(np.atleast_1d(np.asarray(gains.K1)))


def check_program(program: str, scenarios=None) -> None:
    """An evaluator's program: ``"metrics"`` (on the nominal plant or a scenario set) or
    ``"surrogate"`` (the gradient tuner's, on the nominal plant only); ``scenarios``: the set (or
    anything not ``None`` that stands for one, such as a ``--scenarios`` file)."""
    if program not in PROGRAMS:
        raise ValueError(f"program: one of {PROGRAMS} (got {program!r})")
    if program == "surrogate" and scenarios is not None:
        raise ConfigError("--scenarios: the gradient method tunes on the nominal scenario only")


def gains_vector(gains: Gains) -> np.ndarray:
    """A batch of gains (leading axis m) as (m, 5 + n) in chromosome order (:meth:`Gains.as_vector`)."""
    g = jax.tree_util.tree_map(np.asarray, gains)
    return g._replace(gamma=np.asarray(g.gamma).reshape(len(g.K1), -1)).as_vector()


class PopulationEvaluator:
    """Metrics of a batch of gain sets in one compiled ``jit(vmap(rollout_metrics))`` call per program size.

    ``batch`` gain sets per call, rounded up to ``nd`` (the number of devices) times a power of two,
    at least 2, is the full size; the population axis is sharded over the devices with a
    ``NamedSharding``, and padding slots repeat a real chromosome (their results are dropped).

    With ``evaluator.adaptive_batch`` (default) the programs have the sizes ``sizes`` of ``evaluator.call_sizes``:

    * ``"split"`` (``"auto"`` on CPU devices): ``nd × (2, 3, 4)`` chromosomes (those up to ``batch``
      per device, at least the first), and a call of n chromosomes is the calls of :func:`call_plan` (a generation of 9 is a
      call of 6 and one of 4). On a CPU a call costs in proportion to its batch from 2 per device on,
      so padding is what costs, not the number of calls (docs/performance.md).
    * ``"powers"`` (``"auto"`` elsewhere): ``2nd, 4nd, 8nd, …, batch``, a call of n running on the
      smallest that holds n (chunks of ``batch`` first).

    Each size is compiled on first use, or all at once, in parallel, with ``precompile=True``, as the
    GA does. On the fused kernel's path these programs give a chromosome the same fitness bits whatever
    the size and position (tested for 2, 3, 4, 8 per device; 1 per device, where XLA drops the batch
    axis, rounds differently and is not used); on the generic step they may differ in the 10th digit
    (tested within 1e-6). ``evaluator.adaptive_batch = false``: the full size only.

    Under ``sim.policy = "multirate"`` a member that diverges is simulated again on the uniform grid
    (a second program, compiled on first need) and that result counts: the 2.5-ms coarse steps stay
    inside SRK4's stability bound for the nominal plant's GA box but not for every plant, and a
    numerical blow-up must never be scored as a bad controller (``n_fallback`` counts them).

    With the program cache on (:func:`jaxuw.run.compile_cache.enable`, as the CLI does) each size is
    first looked up there, and a program built here is stored there for the next run.

    ``n_calls`` counts evaluator calls (one per GA generation), ``n_programs_run`` the compiled calls
    they made; ``n_traces`` counts how many times the rollout was traced (once per batch size built here);
    ``n_loaded`` how many programs came from the program cache; ``compile_s`` is the total tracing +
    XLA compilation + loading time.
    """

    def __init__(
        self,
        cfg: Config,
        batch: int,
        scenarios: ScenarioSet | None = None,
        precompile: bool = False,
        program: str = "metrics",
    ):
        check_program(program, scenarios)
        self.program = program

        self.cfg, self.n_traces, self.n_loaded, self.n_calls, self.compile_s = cfg, 0, 0, 0, 0.0
        self.n_programs_run = 0  # compiled calls: several per evaluator call where the plan splits it
        self.scenarios = scenarios
        self._fallback: PopulationEvaluator | None = None
        self.n_fallback = 0  # rollouts re-simulated on the uniform grid after diverging under multirate
        ctrl, sim, hw = cfg.controller, cfg.sim, cfg.evaluator
        if hw.cache_max_mb:
            compile_cache.set_limit(hw.cache_max_mb)
        self.devices = local_devices(hw)
        nd = len(self.devices)
        # at least 2 chromosomes per device: 2, 3, 4 ("split") or a power of two ("powers") per device
        # give every row the same bits whatever the batch size, the row's position and the split into
        # calls (tests/test_tune.py::test_fitness_bits_do_not_depend_on_the_batch), which lets `jaxuw
        # tune --seeds N` evaluate N runs together and still equal N single runs; one per device (XLA
        # drops the batch axis) rounds some rows differently, in the 9th–12th digit
        per_device = max(2, -(-batch // nd))
        self.batch = nd * (1 << (per_device - 1).bit_length())
        self.sizes = [self.batch]
        self.split = (
            program == "metrics"
            and hw.adaptive_batch
            and (
                hw.call_sizes == "split"
                or (hw.call_sizes == "auto" and all(d.platform == "cpu" for d in self.devices))
            )
        )
        if self.split:
            self.sizes = [nd * p for p in SPLIT_PER_DEVICE if p <= max(SPLIT_PER_DEVICE[0], per_device)]
        elif hw.adaptive_batch and program == "metrics":
            self.sizes = sorted({nd * 2**k for k in range(1, 64) if nd * 2**k < self.batch} | {self.batch})
        mesh = Mesh(np.array(self.devices), ("population",))
        self._sharded = NamedSharding(mesh, PartitionSpec("population"))
        replicated = NamedSharding(mesh, PartitionSpec())

        def population_metrics(gains, plant, task):
            self.n_traces += 1
            if program == "surrogate":  # log F̃, the metrics and ∂ log F̃ / ∂gains, per gain set

                def value(g):
                    return rollout_surrogate(g, plant, task, ctrl, sim, SURROGATE_P)

                (loss, metrics), grad = jax.vmap(jax.value_and_grad(value, has_aux=True))(gains)
                return {**metrics.flat(), "loss": loss, "grad": grad}
            one = lambda g, p, t: rollout_metrics(g, p, t, ctrl, sim)  # noqa: E731
            if scenarios is not None:  # population × scenarios: (B, S) rollouts in one call
                per_scenario = jax.vmap(one, in_axes=(None, 0, 0))
                return jax.vmap(per_scenario, in_axes=(0, None, None))(gains, plant, task).flat()
            return jax.vmap(one, in_axes=(0, None, None))(gains, plant, task).flat()

        name = "population_metrics" if program == "metrics" else "population_surrogate"
        population_metrics.__name__ = population_metrics.__qualname__ = compile_cache.program_name(name)
        with precision_context(sim):
            dt = dtype_of(sim)
            if scenarios is None:
                plant, task = as_arrays(cfg.plant, dt), as_arrays(cfg.task, dt)
            else:
                plant, task = scenarios.stacked(dt)
            self._key_parts = (
                "PopulationEvaluator",
                program,
                cfg.plant,
                cfg.task,
                ctrl,
                sim,
                compile_cache.tree_digest((plant, task)),
                SURROGATE_P if program == "surrogate" else None,
            )
            self._plant = global_array(plant, replicated)
            self._task = global_array(task, replicated)
            self._fn = jax.jit(
                population_metrics,
                in_shardings=(self._sharded, replicated, replicated),
                out_shardings=self._sharded,
            )
        self._compiled: dict[int, Any] = {}
        if precompile:  # every size now, XLA's compilations side by side (see :meth:`precompile`)
            self.precompile()
        else:
            self._program(self.sizes[-1])  # the largest size now: a problem shows before the run starts

    def _lowered(self, size: int):
        with precision_context(self.cfg.sim):
            one, n = np.ones(size), len(self.cfg.plant.m_dry)
            example = self._gains(Gains(K1=one, K2=one, psi=one, gamma=np.ones((size, n)), mu=one, B=one))
            return self._fn.lower(example, self._plant, self._task)

    def _key(self, size: int) -> str | None:
        """The program cache's key of the ``size`` program (``None``: cache off, or several processes)."""
        return compile_cache.key_for(self.devices, *self._key_parts, size)

    def _load(self, size: int) -> bool:
        """Take the ``size`` program from the program cache if it is there."""
        key = self._key(size)
        program = compile_cache.load_program(key, self.devices)
        if program is not None:
            self._compiled[size] = program
            self.n_loaded += 1
        return program is not None

    def _store(self, size: int) -> None:
        compile_cache.store_program(self._key(size), self._compiled[size])

    def _program(self, size: int):
        if size not in self._compiled:
            t0 = time.perf_counter()
            key = self._key(size)
            with precision_context(self.cfg.sim):
                self._compiled[size], loaded = compile_cache.build(
                    key, self.devices, lambda: self._lowered(size)
                )
            self.n_loaded += loaded
            self.compile_s += time.perf_counter() - t0
        return self._compiled[size]

    def precompile(self, threads: int | None = None) -> None:
        """Compile every program size of ``evaluator.adaptive_batch`` now instead of on first need: traced
        and lowered one after the other (Python), each handed to XLA to compile in one of ``threads``
        threads (default: the CPUs this process may use) as soon as it is lowered, so that XLA's
        compilations (which release the GIL) overlap each other and the next size's tracing. A GA
        uses every size (its late generations are small), and two compilations on two cores take
        about the time of one (docs/performance.md); sizes already compiled are skipped."""

        t0 = time.perf_counter()
        cpus = xla_setup.usable_cores()
        # from the program cache first, one after the other (loading two side by side breaks them)
        todo = [s for s in self.sizes if s not in self._compiled and not self._load(s)]
        if not todo:
            self.compile_s += time.perf_counter() - t0
            return

        def compile_one(low):
            with precision_context(self.cfg.sim):
                return compile_cache.compile_fresh(low)

        with ThreadPoolExecutor(max(1, min(threads or cpus, len(todo)))) as pool:
            futures = [(s, pool.submit(compile_one, self._lowered(s))) for s in todo]
            for s, fut in futures:
                self._compiled[s], fresh = fut.result()
                if fresh:
                    self._store(s)
        self.compile_s += time.perf_counter() - t0

    def _gains(self, gains):
        cast = jax.tree_util.tree_map(lambda a: np.asarray(a, dtype_of(self.cfg.sim)), gains)
        return global_array(cast, self._sharded)

    def __call__(self, gains: Gains) -> dict[str, np.ndarray]:
        """Metrics of a batch of gain sets (host arrays with a leading axis m, any values): fitness (m,),
        diverged (m,), max_abs_e1/ftilde (m, n), and with ``fitness.terms`` set every objective term
        (``e1_iae`` … ``saturation``, (m, n): :class:`~jaxuw.sim.metrics.Objectives`).

        ``program="surrogate"``: also ``loss`` (m,), log F̃, and ``grad`` (m, 5 + n), ∂ log F̃ / ∂gains in
        chromosome order (:func:`gains_vector`); no stability fallback. With a scenario set: ``fitness`` is the set's aggregate (``+inf`` if any scenario
        diverged), ``diverged`` any, ``max_abs_e1``/``max_abs_ftilde`` (and the terms) the worst over scenarios,
        and ``scenario_fitness``/``scenario_diverged`` (m, S) the per-scenario values.
        """
        gains = jax.tree_util.tree_map(np.asarray, gains)
        res = self._raw(gains)
        if self.program == "surrogate":
            return {**res, "grad": gains_vector(res["grad"])}
        bad = res["diverged"] if res["diverged"].ndim == 1 else res["diverged"].any(axis=1)
        res = uniform_fallback(self.cfg, gains, res, bad, self._uniform_raw)
        if self.scenarios is None:
            return res
        terms = {k: res[k].max(axis=1) for k in Objectives._fields if k in res}  # each term's worst
        return {
            "fitness": aggregate(res["fitness"], res["diverged"], self.scenarios.aggregate),
            "diverged": res["diverged"].any(axis=1),
            "max_abs_e1": res["max_abs_e1"].max(axis=1),
            "max_abs_ftilde": res["max_abs_ftilde"].max(axis=1),
            **terms,
            "scenario_fitness": res["fitness"],
            "scenario_diverged": res["diverged"],
        }

    def _uniform_raw(self, gains: Gains, uniform_cfg: Config) -> dict[str, np.ndarray]:
        """Per-rollout metrics on the uniform grid (the stability fallback's evaluator, compiled on
        first need; its compile time and traces count as this evaluator's)."""
        if self._fallback is None:
            self._fallback = PopulationEvaluator(uniform_cfg, self.batch, self.scenarios)
        compile0, traces0, loaded0 = (
            self._fallback.compile_s,
            self._fallback.n_traces,
            self._fallback.n_loaded,
        )
        out = self._fallback._raw(gains)
        self.compile_s += self._fallback.compile_s - compile0
        self.n_traces += self._fallback.n_traces - traces0
        self.n_loaded += self._fallback.n_loaded - loaded0
        self.n_fallback += len(gains.K1)
        return out

    def plan(self, m: int) -> list:
        """The (chromosomes, program size) of the calls that evaluate ``m`` chromosomes, in order."""
        if self.split:
            sizes = call_plan(m, self.sizes)
            return [(min(s, m - sum(sizes[:i])), s) for i, s in enumerate(sizes)]
        calls = []
        for lo in range(0, m, self.batch):
            n = min(self.batch, m - lo)
            calls.append((n, next(s for s in self.sizes if s >= n)))
        return calls

    def _raw(self, gains: Gains) -> dict[str, np.ndarray]:
        """The compiled calls of :meth:`plan` on ``gains``: per-rollout metrics."""
        parts, lo = [], 0
        for n, size in self.plan(len(gains.K1)):
            chunk = jax.tree_util.tree_map(lambda a: a[lo : lo + n], gains)
            lo += n
            program = self._program(size)
            pad = size - n
            if pad:
                chunk = jax.tree_util.tree_map(
                    lambda a: np.concatenate([a, np.repeat(a[:1], pad, axis=0)]), chunk
                )
            with precision_context(self.cfg.sim):
                out = program(self._gains(chunk), self._plant, self._task)
                parts.append({k: jax.tree_util.tree_map(lambda v: gather(v)[:n], v) for k, v in out.items()})
            self.n_programs_run += 1
        self.n_calls += 1
        return {
            k: jax.tree_util.tree_map(lambda *v: np.concatenate(v), *[p[k] for p in parts]) for k in parts[0]
        }


def global_array(tree, sharding):
    """Host arrays (the same on every process) as global arrays laid out by ``sharding``; each
    process fills only its addressable shards (``jax.make_array_from_callback``)."""
    return jax.tree_util.tree_map(
        lambda a: jax.make_array_from_callback(np.shape(a), sharding, lambda idx: np.asarray(a)[idx]), tree
    )


def gather(x) -> np.ndarray:
    """A (possibly multi-process) global array as one host array, on every process."""
    if jax.process_count() == 1:
        return np.asarray(x)

    return np.asarray(multihost_utils.process_allgather(x, tiled=True))


#: the evaluators :func:`evaluate` keeps, least recently used last out
_EVALUATORS: OrderedDict[str, PopulationEvaluator] = OrderedDict()
EVALUATE_KEEPS = 8


def evaluate(gains_batch: Gains, config: Config | None = None) -> dict[str, np.ndarray]:
    """Metrics of a batch of NN-DO gain sets (leading axis on every leaf): ``jaxuw.evaluate``.

    Returns NumPy arrays: ``max_abs_e1`` (B, n), ``max_abs_ftilde`` (B, n), ``fitness`` (B,),
    ``diverged`` (B,), and with ``fitness.terms`` set every objective term (B, n). Diverged members get ``inf`` and never disturb the others. Under the multirate
    policy a diverged member is simulated again on the uniform grid, and that result counts. It is
    the tuners' evaluator (:class:`PopulationEvaluator`), so a gain set gets the fitness bits a GA
    gives it; the last ``EVALUATE_KEEPS`` evaluators (per configuration and batch size) are kept, so
    a repeated call does not compile again.
    """
    cfg = config or Config()
    validate(cfg)
    m = batch_size(gains_batch)
    key = json.dumps([to_dict(cfg), m], sort_keys=True, default=str)
    ev = _EVALUATORS.pop(key, None) or PopulationEvaluator(cfg, m)
    _EVALUATORS[key] = ev
    while len(_EVALUATORS) > EVALUATE_KEEPS:
        _EVALUATORS.popitem(last=False)
    return ev(gains_batch)

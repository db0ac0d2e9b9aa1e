"""Scenario ensembles for robust tuning: many perturbed plants and tasks evaluated at once.

A scenario is a (:class:`~jaxuw.config.params.Plant`, :class:`~jaxuw.config.params.Task`) pair derived from the
run's configuration. A scenario file (TOML) lists them explicitly, samples them with a seed, or both::

    aggregate = "worst"            # worst | mean | qNN (NN-th percentile, e.g. q90); --aggregate overrides
    include_nominal = true         # scenario 0 = the configuration itself (default false)

    [sample]                       # `count` scenarios drawn uniformly with `seed`
    count = 64
    seed = 0
    [sample.current]               # absolute values: uniform in [lo, hi]
    base = [0.3, 0.8]              # m/s       (plant.current.base)
    step = [0.5, 1.5]              # m/s       (the size of the current step)
    step_time = [20.0, 50.0]       # s
    direction = [-0.5, 0.5]        # rad from +x
    oscillation_amplitude = [0.0, 0.2]   # m/s
    oscillation_frequency = [0.5, 2.0]   # rad/s
    [sample.plant]                 # relative: value × (1 + u), u uniform in [lo, hi]
    m_dry = [-0.2, 0.2]            # dry mass (both links by the same factor)
    ca = [-0.3, 0.3]               # added-mass coefficient
    cd = [-0.3, 0.3]               # drag coefficient
    rho = [-0.03, 0.03]            # water density (added mass and drag; G uses m_i - b_i = m_dry)
    [sample.task]                  # relative, like [sample.plant]
    amplitude = [-0.2, 0.2]
    frequency = [-0.2, 0.2]

    [[scenario]]                   # explicit scenarios, after the sampled ones
    name = "cross current"
    current = { base = 1.0, step = 0.0, direction = 1.5708 }   # absolute
    plant = { cd = 0.2 }           # relative, as in [sample.plant]
    task = { amplitude = -0.1 }    # relative

Each perturbation is one number per scenario applied to every entry of the field (both links, both
joints) [decision: keeps the arm's proportions and the paper's trajectory shape]. Durations and the
evaluation window stay the configuration's (they fix the number of steps). Every scenario is
validated like a configuration, with its index and name in the message.

The aggregate fitness of a chromosome over S scenarios (:func:`aggregate`) is ``+inf`` when it
diverges in *any* scenario.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from typing import Any

import jax
import numpy as np

from jaxuw.config import ConfigError, validate
from jaxuw.config.text import dumps_toml, load_toml, toml_value
from jaxuw.sim.simulate import as_arrays

CURRENT_KEYS = ("base", "step", "step_time", "direction", "oscillation_amplitude", "oscillation_frequency")
PLANT_KEYS = ("m_dry", "ca", "cd", "rho")
TASK_KEYS = ("amplitude", "frequency")
GROUPS = {"current": CURRENT_KEYS, "plant": PLANT_KEYS, "task": TASK_KEYS}
TOP_KEYS = ("aggregate", "include_nominal", "sample", "scenario")


def check_aggregate(how: str, what: str = "aggregate") -> str:
    """``worst``, ``mean`` or ``qNN`` with 0 ≤ NN ≤ 100 (e.g. ``q90``, ``q50`` = median)."""
    if how in ("worst", "mean"):
        return how
    m = re.fullmatch(r"q(\d+(\.\d+)?)", str(how))
    if m and 0 <= float(m.group(1)) <= 100:
        return how
    raise ConfigError(f"{what}: must be worst, mean or qNN with NN in [0, 100], e.g. q90 (got {how!r})")


def aggregate(fitness: np.ndarray, diverged: np.ndarray, how: str) -> np.ndarray:
    """Aggregate fitness (..., S) → (...): worst = max, mean, qNN = NN-th percentile (linear
    interpolation); ``+inf`` where any scenario diverged (a non-finite fitness counts as diverged)."""
    fitness = np.asarray(fitness, np.float64)
    bad = np.asarray(diverged, bool) | ~np.isfinite(fitness)
    safe = np.where(bad, 0.0, fitness)
    if how == "worst":
        out = safe.max(axis=-1)
    elif how == "mean":
        out = safe.mean(axis=-1)
    else:
        out = np.quantile(safe, float(how[1:]) / 100.0, axis=-1)
    return np.where(bad.any(axis=-1), np.inf, out)


@dataclasses.dataclass(frozen=True)
class ScenarioSet:
    """S scenarios: ``plants``/``tasks`` are lists of host parameter objects (one per scenario),
    ``names`` their labels, ``values`` the perturbations drawn or listed (for reports), ``spec`` the
    parsed file (a plain dict: what a resumed run must match), ``aggregate`` how to combine."""

    plants: tuple[Any, ...]
    tasks: tuple[Any, ...]
    names: tuple[str, ...]
    values: tuple[dict[str, float], ...]
    spec: dict[str, Any]
    aggregate: str = "worst"
    source: str | None = None  # the file's text, copied into a run directory

    @property
    def size(self) -> int:
        return len(self.plants)

    def with_aggregate(self, how: str | None) -> ScenarioSet:
        return (
            self if how is None else dataclasses.replace(self, aggregate=check_aggregate(how, "--aggregate"))
        )

    def to_toml(self) -> str:
        """The set as a scenario file (the parsed spec with the effective aggregate): what a run
        directory keeps as ``scenarios.toml``, so that a resume rebuilds exactly this set."""

        spec = {k: v for k, v in self.spec.items() if k != "scenario"}
        spec["aggregate"] = self.aggregate
        text = "# written by jaxuw from the scenario set of this run\n" + dumps_toml(spec)
        for sc in self.spec.get("scenario", []):
            text += "\n[[scenario]]\n"
            for k, v in sc.items():
                if isinstance(v, dict):
                    v = "{ " + ", ".join(f"{kk} = {toml_value(vv)}" for kk, vv in v.items()) + " }"
                    text += f"{k} = {v}\n"
                else:
                    text += f"{k} = {toml_value(v)}\n"
        return text

    def fingerprint(self) -> str:
        """What identifies the set for a resume check: the parsed file and the aggregate."""
        spec = {k: v for k, v in self.spec.items() if k != "aggregate"}  # the effective one counts
        return json.dumps({"spec": spec, "aggregate": self.aggregate}, sort_keys=True)

    def stacked(self, dtype):
        """(plants, tasks) as single pytrees whose leaves have a leading scenario axis (host arrays)."""

        def stack(items):
            arrs = [as_arrays(x, dtype) for x in items]
            return jax.tree_util.tree_map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *arrs)

        return stack(self.plants), stack(self.tasks)


def _range(where: str, v) -> tuple[float, float]:
    if (
        not isinstance(v, list)
        or len(v) != 2
        or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)
        or v[0] > v[1]
    ):
        raise ConfigError(
            f"{where}: must be a range [lo, hi] of two finite numbers with lo <= hi (got {v!r})"
        )
    return float(v[0]), float(v[1])


def _apply(cfg, where: str, values: dict[str, dict[str, float]]):
    """The (plant, task) of one scenario: absolute current values, relative plant/task factors."""
    plant, task = cfg.plant, cfg.task
    cur = dataclasses.replace(plant.current, **values.get("current", {}))
    pk = {}
    for k, u in values.get("plant", {}).items():
        if u <= -1:
            raise ConfigError(f"{where}.plant.{k}: a relative change must be > -1 (got {u!r})")
        old = getattr(plant, k)
        pk[k] = tuple(x * (1 + u) for x in old) if isinstance(old, tuple) else old * (1 + u)
    tk = {}
    for k, u in values.get("task", {}).items():
        if u <= -1:
            raise ConfigError(f"{where}.task.{k}: a relative change must be > -1 (got {u!r})")
        tk[k] = tuple(x * (1 + u) for x in getattr(task, k))
    plant = dataclasses.replace(plant, current=cur, **pk)
    task = dataclasses.replace(task, **tk)
    try:
        validate(cfg.replace(plant=plant, task=task))
    except ConfigError as exc:
        raise ConfigError(f"{where}: gives an invalid scenario ({exc})") from None
    return plant, task


def from_spec(spec: dict[str, Any], cfg, source: str | None = None, what: str = "--scenarios") -> ScenarioSet:
    """Build a :class:`ScenarioSet` from a parsed scenario file, on top of the configuration ``cfg``."""
    if not isinstance(spec, dict):
        raise ConfigError(f"{what}: must be a table")
    for k in spec:
        if k not in TOP_KEYS:
            raise ConfigError(f"{what}: unknown key '{k}' (allowed: {', '.join(TOP_KEYS)})")
    how = check_aggregate(spec.get("aggregate", "worst"), f"{what}: aggregate")
    include_nominal = spec.get("include_nominal", False)
    if not isinstance(include_nominal, bool):
        raise ConfigError(f"{what}: include_nominal: must be true or false (got {include_nominal!r})")
    drawn: list[tuple[str, dict[str, dict[str, float]]]] = []
    if include_nominal:
        drawn.append(("nominal", {}))
    sample = spec.get("sample")
    if sample is not None:
        if not isinstance(sample, dict):
            raise ConfigError(f"{what}: sample: must be a table, e.g. [sample]")
        allowed = ("count", "seed", *GROUPS)
        for k in sample:
            if k not in allowed:
                raise ConfigError(f"{what}: unknown key 'sample.{k}' (allowed: {', '.join(allowed)})")
        count, seed = sample.get("count"), sample.get("seed", 0)
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise ConfigError(f"{what}: sample.count: must be an integer >= 1 (got {count!r})")
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ConfigError(f"{what}: sample.seed: must be an integer >= 0 (got {seed!r})")
        ranges = {}
        for g, keys in GROUPS.items():
            tab = sample.get(g, {})
            if not isinstance(tab, dict):
                raise ConfigError(f"{what}: sample.{g}: must be a table, e.g. [sample.{g}]")
            for k, v in tab.items():
                if k not in keys:
                    raise ConfigError(f"{what}: unknown key 'sample.{g}.{k}' (allowed: {', '.join(keys)})")
                ranges[(g, k)] = _range(f"{what}: sample.{g}.{k}", v)
        rng = np.random.default_rng(seed)
        order = sorted(ranges)  # a fixed draw order: the set depends only on the file
        for i in range(count):
            vals: dict[str, dict[str, float]] = {}
            for g, k in order:
                lo, hi = ranges[(g, k)]
                vals.setdefault(g, {})[k] = float(rng.uniform(lo, hi))
            drawn.append((f"sample {i}", vals))
    listed = spec.get("scenario", [])
    if not isinstance(listed, list):
        raise ConfigError(f"{what}: scenario: must be an array of tables, e.g. [[scenario]]")
    for j, sc in enumerate(listed):
        where = f"{what}: scenario[{j}]"
        if not isinstance(sc, dict):
            raise ConfigError(f"{where}: must be a table")
        vals = {}
        for k, tab in sc.items():
            if k == "name":
                continue
            if k not in GROUPS:
                raise ConfigError(f"{where}: unknown key '{k}' (allowed: name, {', '.join(GROUPS)})")
            if not isinstance(tab, dict):
                raise ConfigError(f"{where}.{k}: must be a table, e.g. {k} = {{ ... }}")
            for kk, v in tab.items():
                if kk not in GROUPS[k]:
                    raise ConfigError(f"{where}: unknown key '{k}.{kk}' (allowed: {', '.join(GROUPS[k])})")
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise ConfigError(f"{where}.{k}.{kk}: must be a finite number (got {v!r})")
                vals.setdefault(k, {})[kk] = float(v)
        drawn.append((str(sc.get("name", f"scenario {j}")), vals))
    if not drawn:
        raise ConfigError(
            f"{what}: no scenarios (give [sample] with a count, [[scenario]] tables, "
            "or include_nominal = true)"
        )
    plants, tasks = [], []
    for i, (name, vals) in enumerate(drawn):
        p, t = _apply(cfg, f"{what}: scenario {i} ({name})", vals)
        plants.append(p)
        tasks.append(t)
    flat = tuple({f"{g}.{k}": v for g, tab in vals.items() for k, v in tab.items()} for _, vals in drawn)
    return ScenarioSet(
        tuple(plants),
        tuple(tasks),
        tuple(n for n, _ in drawn),
        flat,
        json.loads(json.dumps(spec)),
        how,
        source,
    )


def load(path: str, cfg, what: str = "--scenarios") -> ScenarioSet:
    """Read a scenario file (TOML) and build its set on top of ``cfg``."""
    spec = load_toml(path, what)
    with open(path, encoding="utf-8") as fh:
        source = fh.read()
    return from_spec(spec, cfg, source=source, what=what)

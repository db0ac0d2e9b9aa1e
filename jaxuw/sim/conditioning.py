"""Is a fitness value trustworthy to its digits? Conditioning and the accuracy guard (README "Step size and precision").

Some closed loops amplify round-off: a transiently unstable oscillation grows from 1e-14 to 1e-6 rad
and its peak sets max|f̃_T|, so the fitness moves by tens of per cent under a 1e-13 rad change of
φ(0). No step size converges such a value. :func:`fitness_spread` measures it: the fitness under
±δ perturbations of each φ_j(0) on the uniform fine grid, and the relative spread

.. math:: s = \\frac{\\max_k F_k - \\min_k F_k}{\\min_k F_k}

over the nominal and the 2n perturbed runs. :func:`accuracy_guard` compares the default step-size
policy with a uniform dt/4 reference for a set of gains, excluding those whose spread exceeds the
tolerance (their digits mean nothing at any step). ``jaxuw simulate --conditioning`` and
``tests/test_accuracy.py`` use them; ``scripts/accuracy_guard.py`` runs the guard over 60 s.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Dict, List, Optional

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from jaxuw.config import Config, validate
from jaxuw.model.task import initial_condition
from jaxuw.params import Gains
from jaxuw.sim.rollout import rollout_metrics
from jaxuw.sim.simulate import (
    as_arrays,
    dtype_of,
    precision_context,
    uniform_fallback,
    uniform_policy,
)

#: default perturbation of φ(0), rad
DELTA = 1e-12


def _uniform(cfg: Config, dt: Optional[float] = None) -> Config:
    ucfg = uniform_policy(cfg)
    return ucfg if dt is None else ucfg.replace(sim=dataclasses.replace(ucfg.sim, dt=dt))


def _perturbed_tasks(cfg: Config, delta: float, per_joint: bool = True):
    """φ(0) nominal, then +δ and −δ on each joint in turn (2n + 1 initial states), or with
    ``per_joint=False`` on all joints together (3 states); as a list of Tasks."""
    phi0 = np.asarray(initial_condition(cfg.task)[0], float)
    rows = [phi0]
    if not per_joint:
        rows += [phi0 + delta, phi0 - delta]
    for j in range(len(phi0) if per_joint else 0):
        for sign in (1.0, -1.0):
            p = phi0.copy()
            p[j] += sign * delta
            rows.append(p)
    return [dataclasses.replace(cfg.task, phi0=tuple(float(v) for v in p)) for p in rows]


def fitness_spread(gains: Gains, config: Optional[Config] = None, delta: float = DELTA,
                   per_joint: bool = True) -> Dict[str, np.ndarray]:
    """Fitness of each gain set (leading axis B) under φ(0) perturbations, uniform grid of ``sim.dt``.

    Returns ``fitness`` (B, 2n+1: nominal first; (B, 3) with ``per_joint=False``, which moves all
    joints together and costs fewer runs), ``spread`` (B,) as defined in the module docstring
    (``inf`` when any run diverged), and ``delta``.
    """
    cfg = config or Config()
    validate(cfg)
    ucfg = _uniform(cfg)
    tasks = _perturbed_tasks(ucfg, delta, per_joint)
    with precision_context(ucfg.sim):
        dt = dtype_of(ucfg.sim)
        stacked = jax.tree_util.tree_map(lambda *v: np.stack(v), *[as_arrays(t, dt) for t in tasks])
        g = as_arrays(gains, dt)

        def one(gi, task):
            return rollout_metrics(gi, as_arrays(ucfg.plant, dt), task, ucfg.controller, ucfg.sim).fitness

        fit = _sharded(jax.vmap(jax.vmap(one, in_axes=(None, 0)), in_axes=(0, None)), g, stacked)
    lo, hi = fit.min(axis=1), fit.max(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        spread = np.where(np.isfinite(hi), (hi - lo) / lo, np.inf)
    return {"fitness": fit, "spread": spread, "delta": delta}


def _sharded(fn, batched, replicated):
    """``fn(batched, replicated)`` with the leading axis of ``batched`` sharded over the local devices
    (padded with copies of its first member to a multiple of their number); returns host arrays."""

    devices = jax.local_devices()
    m = len(jax.tree_util.tree_leaves(batched)[0])
    pad = -m % len(devices)
    batched = jax.tree_util.tree_map(lambda a: np.concatenate([a, np.repeat(a[:1], pad, axis=0)]), batched)
    mesh = Mesh(np.array(devices), ("batch",))
    split, whole = NamedSharding(mesh, PartitionSpec("batch")), NamedSharding(mesh, PartitionSpec())
    out = jax.jit(fn, in_shardings=(split, whole), out_shardings=split)(batched, replicated)
    return jax.tree_util.tree_map(lambda a: np.asarray(a)[:m], out)


def _fitness_of(gains: Gains, cfg: Config) -> np.ndarray:
    """Fitness of a batch of gain sets under ``cfg``, sharded over the local devices."""
    with precision_context(cfg.sim):
        dt = dtype_of(cfg.sim)

        def many(g, pt):
            plant, task = pt
            return jax.vmap(lambda gi: rollout_metrics(gi, plant, task, cfg.controller, cfg.sim).fitness)(g)

        return _sharded(many, as_arrays(gains, dt), (as_arrays(cfg.plant, dt), as_arrays(cfg.task, dt)))


def accuracy_guard(gains: Gains, config: Optional[Config] = None, *, tolerance: float = 1e-3,
                   exclude_above: Optional[float] = None, reference_divisor: int = 4,
                   delta: float = DELTA, per_joint: bool = True) -> List[Dict[str, Any]]:
    """For each gain set: fitness under ``config``'s policy, a uniform ``dt / reference_divisor``
    reference, their relative difference, the conditioning spread, and whether the member is excluded
    (spread > ``exclude_above``, default ``tolerance``) or passes (difference <= ``tolerance``)."""
    exclude_above = tolerance if exclude_above is None else exclude_above
    cfg = config or Config()
    validate(cfg)
    fast = _fitness_of(gains, cfg)
    fast = uniform_fallback(cfg, gains, {"fitness": fast}, ~np.isfinite(fast),
                            lambda g, u: {"fitness": _fitness_of(g, u)})["fitness"]
    ref = _fitness_of(gains, _uniform(cfg, cfg.sim.dt / reference_divisor))
    spread = fitness_spread(gains, cfg, delta, per_joint)["spread"]
    rows = []
    for i in range(len(fast)):
        f, r = float(fast[i]), float(ref[i])
        rel = abs(f / r - 1.0) if np.isfinite(f) and np.isfinite(r) else float("inf")
        excluded = bool(spread[i] > exclude_above)
        rows.append({"fitness": f, "reference": r, "rel_diff": rel, "spread": float(spread[i]),
                     "excluded": excluded, "passes": excluded or rel <= tolerance})
    return rows

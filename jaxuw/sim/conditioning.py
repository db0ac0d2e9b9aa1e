"""Is a fitness value trustworthy to its digits? Conditioning and the accuracy guard (docs/guide/accuracy.md).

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
from typing import Any

import numpy as np

from jaxuw.config import Config, validate
from jaxuw.config.params import Gains
from jaxuw.model.task import initial_condition
from jaxuw.sim.evaluator import PopulationEvaluator, batch_size
from jaxuw.sim.scenarios import ScenarioSet
from jaxuw.sim.simulate import uniform_policy

#: default perturbation of φ(0), rad
DELTA = 1e-12


def _uniform(cfg: Config, dt: float | None = None) -> Config:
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


def fitness_spread(
    gains: Gains, config: Config | None = None, delta: float = DELTA, per_joint: bool = True
) -> dict[str, np.ndarray]:
    """Fitness of each gain set (leading axis B) under φ(0) perturbations, uniform grid of ``sim.dt``.

    Returns ``fitness`` (B, 2n+1: nominal first; (B, 3) with ``per_joint=False``, which moves all
    joints together and costs fewer runs), ``spread`` (B,) as defined in the module docstring
    (``inf`` when any run diverged), and ``delta``. The perturbed initial states are a scenario set
    of the evaluator (population × scenarios in one call).
    """
    cfg = config or Config()
    validate(cfg)
    ucfg = _uniform(cfg)
    tasks = _perturbed_tasks(ucfg, delta, per_joint)
    states = ScenarioSet(
        plants=tuple(ucfg.plant for _ in tasks),
        tasks=tuple(tasks),
        names=tuple(f"phi0-{i}" for i in range(len(tasks))),
        values=tuple({} for _ in tasks),
        spec={"phi0_perturbation": delta},
        aggregate="worst",
    )
    fit = PopulationEvaluator(ucfg, batch_size(gains), scenarios=states)(gains)["scenario_fitness"]
    lo, hi = fit.min(axis=1), fit.max(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        spread = np.where(np.isfinite(hi), (hi - lo) / lo, np.inf)
    return {"fitness": fit, "spread": spread, "delta": delta}


def _fitness_of(gains: Gains, cfg: Config) -> np.ndarray:
    """Fitness of a batch of gain sets under ``cfg`` (with the evaluator's stability fallback)."""
    return PopulationEvaluator(cfg, batch_size(gains))(gains)["fitness"]


def accuracy_guard(
    gains: Gains,
    config: Config | None = None,
    *,
    tolerance: float = 1e-3,
    exclude_above: float | None = None,
    reference_divisor: int = 4,
    delta: float = DELTA,
    per_joint: bool = True,
) -> list[dict[str, Any]]:
    """For each gain set: fitness under ``config``'s policy, a uniform ``dt / reference_divisor``
    reference, their relative difference, the conditioning spread, and whether the member is excluded
    (spread > ``exclude_above``, default ``tolerance``) or passes (difference <= ``tolerance``)."""
    exclude_above = tolerance if exclude_above is None else exclude_above
    cfg = config or Config()
    validate(cfg)
    fast = _fitness_of(gains, cfg)
    ref = _fitness_of(gains, _uniform(cfg, cfg.sim.dt / reference_divisor))
    spread = fitness_spread(gains, cfg, delta, per_joint)["spread"]
    rows = []
    for i in range(len(fast)):
        f, r = float(fast[i]), float(ref[i])
        rel = abs(f / r - 1.0) if np.isfinite(f) and np.isfinite(r) else float("inf")
        excluded = bool(spread[i] > exclude_above)
        rows.append(
            {
                "fitness": f,
                "reference": r,
                "rel_diff": rel,
                "spread": float(spread[i]),
                "excluded": excluded,
                "passes": excluded or rel <= tolerance,
            }
        )
    return rows

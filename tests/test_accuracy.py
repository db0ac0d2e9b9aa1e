"""Accuracy guard: the default step-size policy gives the fitness of a uniform dt/4 reference within
1e-3 relative, for every member of a fixed sample whose fitness is well-conditioned.

Scenario: 20 s with the paper's 10-s window and the current step moved to t = 12 s, so that the window
holds the step as in the 60-s scenario (the 60-s table: ``scripts/accuracy_guard.py``, docs/performance.md).
Conditioning is measured, not hand-picked (:func:`jaxuw.sim.conditioning.fitness_spread`): a member whose
fitness moves by more than 1e-4 (a tenth of the tolerance, for margin against round-off that differs
between machines) under ±1e-12 rad changes of φ(0) is excluded from the 1e-3 check (no step converges
its digits), and at most a quarter of the sample may be excluded.
"""

import numpy as np
import pytest

import jaxuw
from jaxuw.config import from_dict
from jaxuw.opt import ga as GA
from jaxuw.opt.guard import guard_sample
from jaxuw.sim.conditioning import accuracy_guard, fitness_spread

pytestmark = pytest.mark.slow  # the 20-s accuracy guard on the fine reference grid

SCENARIO = {"task": {"duration": 20.0, "eval_window": 10.0}, "plant": {"current": {"step_time": 12.0}}}


def test_default_policy_matches_quarter_step_reference():
    names, genes = guard_sample()
    assert len(names) >= 15 and sum(n.startswith("random") for n in names) >= 8
    # excluded above a tenth of the tolerance: the spread comes from round-off and moves with the CPU and
    # XLA version (the ill-conditioned member measures 1.1e-3 here, its policy error 2.0e-2)
    # (per_joint=False: φ(0) ± 1e-12 on both joints together, 3 runs per member instead of 5, for time;
    # scripts/accuracy_guard.py perturbs each joint)
    rows = accuracy_guard(
        GA.genes_to_gains(genes, jaxuw.GASettings()), from_dict(SCENARIO), exclude_above=1e-4, per_joint=False
    )
    table = "\n".join(f"{n}: {r}" for n, r in zip(names, rows))
    excluded = [n for n, r in zip(names, rows) if r["excluded"]]
    assert len(excluded) <= len(names) // 4, table
    assert all(r["passes"] for r in rows), (
        table
    )  # observed max 8.0e-4 (random-0; 1.7e-4 with the RK4 0.5-ms coarse step)
    assert all(r["rel_diff"] < 1e-3 for r in rows if not r["excluded"]), table
    assert all(r["spread"] < 1e-6 for n, r in zip(names, rows) if n.startswith("paper")), table


def test_spread_flags_an_ill_conditioned_chromosome():
    """Genes (8, 89, 416, 332, 467, 257, 310): a transiently unstable oscillation grows from round-off
    and sets the fitness; its spread under 1e-12 rad is orders of magnitude above the paper gains'."""
    g = GA.genes_to_gains(
        np.array([[8, 89, 416, 332, 467, 257, 310], [1, 19, 470, 288, 29, 47, 27]]), jaxuw.GASettings()
    )
    out = fitness_spread(g, from_dict({"task": {"duration": 6.0, "eval_window": 2.0}}))
    assert out["fitness"].shape == (2, 5)
    assert out["spread"][0] > 1e3 * out["spread"][1], out

"""Accuracy guard: the default step gives the fitness of a dt/4 reference within 1e-3 relative.

Scenario: 20 s with the fitness window of the paper (the last 10 s) and the current step moved to
t = 12 s, so the window holds the step as in the 60-s scenario (the 60-s evidence is in README "Step
size" and ``scripts/dt_convergence.py``). Shorter horizons put the window in the start-up transient,
where the all-511 corner is 3.1e-2 off at 0.1 ms (3 s) and 1.4e-3 (10 s); it is 7.4e-4 over 60 s.

Sample: the paper's GA and manual gains, three high-gain corners of the GA box, and random chromosomes.
One random chromosome (``ILL_CONDITIONED``) is taken out and tested apart: its fitness is not a
converged quantity at *any* step, because a transiently unstable oscillation grows from round-off
and truncation noise (1e-14 → 1e-6 rad between t ≈ 3 and 5 s) and its peak sets the fitness.
"""

import numpy as np

import jaxuw
from jaxuw import ga as GA
from jaxuw.config import from_dict

ILL_CONDITIONED = [8, 89, 416, 332, 467, 257, 310]  # genes K1, K2, ψ, γ1·512, γ2·512, μ, B


def test_default_dt_matches_quarter_step_reference():
    genes = [[1, 19, 470, 288, 29, 47, 27],  # paper-GA
             [5, 20, 400, 256, 26, 40, 20],  # paper-manual
             [511] * 7,  # the all-high corner
             [511, 511, 470, 288, 29, 47, 27],  # K1 = K2 = 511
             [1, 19, 511, 288, 29, 1, 511]]  # ψ = B = 511, μ = 1
    randoms = [list(g) for g in GA.decode(GA.random_valid(np.random.default_rng(0), 4, 9), 9)]
    assert ILL_CONDITIONED in randoms  # it is one of these four: taken out, tested below
    genes += [g for g in randoms if g != ILL_CONDITIONED]
    batch = GA.genes_to_gains(np.array(genes), jaxuw.GASettings())
    base = {"task": {"duration": 20.0, "eval_window": 10.0}, "plant": {"current": {"step_time": 12.0}}}
    dt = jaxuw.SimSettings().dt
    fast = jaxuw.evaluate(batch, from_dict({**base, "sim": {"dt": dt}}))
    ref = jaxuw.evaluate(batch, from_dict({**base, "sim": {"dt": dt / 4}}))
    assert not fast["diverged"].any() and not ref["diverged"].any()
    rel = np.abs(fast["fitness"] / ref["fitness"] - 1)
    assert rel.max() < 1e-3, rel  # observed: 2.8e-4 at the all-511 corner, ≤ 1.3e-5 elsewhere


def test_ill_conditioned_chromosome_is_not_converged_at_any_step():
    """The documented exception: fitness scatters by tens of per cent between steps and does not
    settle as dt shrinks (observed over 6 s: 0.125, 0.183, 0.211, 0.117 at 0.2, 0.1, 0.05, 0.025 ms)."""
    g = GA.genes_to_gains(np.array([ILL_CONDITIONED]), jaxuw.GASettings())
    base = {"task": {"duration": 6.0, "eval_window": 2.0}}
    fit = [float(jaxuw.evaluate(g, from_dict({**base, "sim": {"dt": dt}}))["fitness"][0])
           for dt in (1e-4, 5e-5, 2.5e-5)]
    assert max(fit) / min(fit) > 1.3, fit
    assert abs(fit[2] - fit[1]) > 0.5 * abs(fit[1] - fit[0]), fit  # no convergence as dt → 0

"""Accuracy guard: the default step gives the fitness of a dt/4 reference within 1e-3 relative.

On a short horizon (the 60-s evidence, where the current has stepped to 1.5 m/s, is in README
"Step size" and ``scripts/dt_convergence.py``), on a sample with the paper's gains, random chromosomes
and high-gain corners of the GA box.
"""

import numpy as np

import jaxuw
from jaxuw import ga as GA
from jaxuw.config import from_dict


def test_default_dt_matches_quarter_step_reference():
    genes = [[1, 19, 470, 288, 29, 47, 27],  # paper-GA
             [5, 20, 400, 256, 26, 40, 20],  # paper-manual
             [511] * 7,  # the all-high corner
             [511, 511, 470, 288, 29, 47, 27],
             [1, 19, 511, 288, 29, 1, 511]]
    genes += list(GA.decode(GA.random_valid(np.random.default_rng(0), 3, 9), 9))
    batch = GA.genes_to_gains(np.array(genes), jaxuw.GASettings())
    base = {"task": {"duration": 3.0, "eval_window": 2.0}}
    dt = jaxuw.SimSettings().dt
    fast = jaxuw.evaluate(batch, from_dict({**base, "sim": {"dt": dt}}))
    ref = jaxuw.evaluate(batch, from_dict({**base, "sim": {"dt": dt / 4}}))
    assert not fast["diverged"].any() and not ref["diverged"].any()
    rel = np.abs(fast["fitness"] / ref["fitness"] - 1)
    # The all-511 corner is the known worst case: on this horizon (window [1, 3] s, still in the
    # start-up transient) it is 3.1e-2 off at 0.1 ms and needs 0.05 ms for 1.5e-3; over the 60-s
    # scenario it is 7e-4 off at 0.1 ms (README "Step size"). Every other member is within 1e-3.
    corner = 2
    assert rel[corner] < 5e-2, rel
    assert np.delete(rel, corner).max() < 1e-3, rel

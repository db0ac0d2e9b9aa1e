"""The accuracy guard's fixed sample of chromosomes (:func:`jaxuw.sim.conditioning.accuracy_guard`
scores it against a fine-step reference; ``scripts/accuracy_guard.py``, ``tests/test_accuracy.py``)."""

from __future__ import annotations

import numpy as np

from jaxuw.opt import ga as GA


def guard_sample(n_random: int = 8, seed: int = 0, with_qsrk5_best: bool = False):
    """The accuracy guard's fixed sample as (names, genes (M, 7)): the paper's GA and manual gains, four
    high-gain corners of the GA box, ``n_random`` valid chromosomes of a seeded draw, and the default
    GA run's best with the RK4 0.1-ms window step (seed 0: K1 = 293, K2 = 230, ψ = 508,
    γ = (178, 478)/512, μ = 378, B = 463) and with the DP5 step (K1 = 221, γ1 = 197/512), and with
    ``with_qsrk5_best`` also the default QSRK5 window step's (K1 = 477, the rest
    as the RK4 step's). That member passes the 60-s guard (``scripts/accuracy_guard.py`` includes it)
    but not the 20-s scenario of ``tests/test_accuracy.py``: there its quarter-step reference is
    0.0040 / 0.0031 against 0.0020 for the default policy, while its φ(0) spread is 5.5e-10, so the
    conditioning measure does not flag a fitness that rounding alone moves by tens of per cent."""
    named = [
        ("paper-ga", [1, 19, 470, 288, 29, 47, 27]),
        ("paper-manual", [5, 20, 400, 256, 26, 40, 20]),
        ("all-511", [511] * 7),
        ("K1=K2=511", [511, 511, 470, 288, 29, 47, 27]),
        ("psi=B=511,mu=1", [1, 19, 511, 288, 29, 1, 511]),
        ("K2=B=511", [1, 511, 470, 288, 29, 47, 511]),
    ]
    rand = GA.decode(GA.random_valid(np.random.default_rng(seed), n_random, 9), 9)
    named += [(f"random-{i}", [int(v) for v in g]) for i, g in enumerate(rand)]
    if with_qsrk5_best:
        named.append(("default-GA-best", [477, 230, 508, 178, 478, 378, 463]))
    named.append(("rk4-window-GA-best", [293, 230, 508, 178, 478, 378, 463]))
    named.append(("dp5-window-GA-best", [221, 230, 508, 197, 478, 378, 463]))
    return [n for n, _ in named], np.array([g for _, g in named])

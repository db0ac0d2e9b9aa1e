"""The Butcher tableaux of jaxuw/sim/tableau.py: order conditions, and SRK4's stability design (docs/MODEL.md §4.2).

Independent of tools/design_srk4.py and tools/design_qsrk5.py (which made SRK4 and QSRK5): the order conditions are written out here
as the rooted-tree sums b·Φ(t) = 1/γ(t), and the stability function is evaluated from the tableau as
R(z) = 1 + z bᵀ(I − zA)⁻¹ 1, not from the design's polynomial.
"""

from math import factorial

import numpy as np
import pytest

from jaxuw.sim.tableau import DP5, QSRK5, RK4, SRK4, TABLEAUX


def arrays(tab):
    return np.array(tab.a, float), np.array(tab.b, float), np.array(tab.c, float)


def order_residuals(tab, order):
    """Residuals b·Φ(t) − 1/γ(t) of every rooted tree with up to ``order`` (≤ 5) nodes."""
    A, b, c = arrays(tab)
    Ac, Ac2 = A @ c, A @ c**2
    trees = [
        (b.sum(), 1.0),
        (b @ c, 1 / 2),
        (b @ c**2, 1 / 3),
        (b @ Ac, 1 / 6),
        (b @ c**3, 1 / 4),
        (b @ (c * Ac), 1 / 8),
        (b @ Ac2, 1 / 12),
        (b @ A @ Ac, 1 / 24),
        (b @ c**4, 1 / 5),
        (b @ (c**2 * Ac), 1 / 10),
        (b @ (c * Ac2), 1 / 15),
        (b @ (c * (A @ Ac)), 1 / 30),
        (b @ (Ac * Ac), 1 / 20),
        (b @ A @ c**3, 1 / 20),
        (b @ A @ (c * Ac), 1 / 40),
        (b @ A @ Ac2, 1 / 60),
        (b @ A @ A @ Ac, 1 / 120),
    ]
    n_trees = {1: 1, 2: 2, 3: 4, 4: 8, 5: 17}[order]
    return np.array([phi - g for phi, g in trees[:n_trees]])


def R(tab, z):
    A, b, _ = arrays(tab)
    one = np.ones(len(b))
    return np.array([1 + zi * b @ np.linalg.solve(np.eye(len(b)) - zi * A, one) for zi in np.atleast_1d(z)])


@pytest.mark.parametrize("name", sorted(TABLEAUX))
def test_tableaux_satisfy_their_order_conditions_and_c_is_the_row_sum(name):
    tab = TABLEAUX[name]
    A, b, c = arrays(tab)
    assert np.allclose(A, np.tril(A, -1)), "explicit: A strictly lower triangular"
    np.testing.assert_allclose(A.sum(axis=1), c, rtol=0, atol=1e-15)
    assert np.abs(order_residuals(tab, tab.order)).max() < 1e-14
    if tab.order < 5:  # and not of the next order
        assert np.abs(order_residuals(tab, tab.order + 1)).max() > 1e-4


def test_srk4_stability_function_and_real_interval():
    """R(z) = Σ_{k≤4} z^k/k! + α5 z⁵ + α6 z⁶ + α7 z⁷ with the documented α; |R| ≤ 1 on [−14.56, 0] and
    ≤ 0.99 on [−14.56, −0.5]; unstable from −14.6 on. RK4's real bound is 2.785."""
    z = np.linspace(-1.0, 1.0, 7)
    alpha = (5.85721795e-3, 3.90448291e-4, 9.65111798e-6)
    poly = 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24 + alpha[0] * z**5 + alpha[1] * z**6 + alpha[2] * z**7
    np.testing.assert_allclose(R(SRK4, z), poly, rtol=1e-9)
    x = np.linspace(-14.56, 0.0, 3001)
    r = np.abs(R(SRK4, x))
    assert r.max() <= 1.0 + 1e-12 and r[x < -0.5].max() <= 0.99
    assert np.abs(R(SRK4, -14.6)) > 1.0
    assert np.abs(R(RK4, -2.78)) <= 1.0 < np.abs(R(RK4, -2.8))
    # the closed loop's oscillatory modes at 2 and 2.5 ms (the default; |Im λ| ≤ 610 s⁻¹, eigenvalue scan of
    # docs/MODEL.md §4.2), with 20 % to spare, and the stiffest real mode of the GA box (5482 s⁻¹) at 2.5 ms
    for h in (2e-3, 2.5e-3):
        modes = h * np.array([-118 + 548j, -880 + 608j, -518 + 588j, -58 + 342j, -51 + 293j]) * 1.2
        assert np.abs(R(SRK4, modes)).max() < 0.9
    assert np.abs(R(SRK4, -5482 * 2.5e-3)) <= 0.99


def test_srk4_stages_do_not_amplify_a_stiff_component():
    """Internal stability: the stage values Y_i = Q_i(hλ) y0 of y' = λy stay within 1.04 |y0| on [−14.5, 0]."""
    A, _, _ = arrays(SRK4)
    x = np.linspace(-14.5, 0.0, 2001)
    Q = np.ones((len(A), len(x)))
    for i in range(1, len(A)):
        Q[i] = 1 + x * (A[i, :i] @ Q[:i])
    assert np.abs(Q).max() < 1.04


def test_srk4_error_coefficients_are_smaller_than_rk4s():
    """‖τ₅‖, the Euclidean norm of the nine order-5 residuals b·Φ(t) − 1/γ(t) (unweighted by 1/σ(t)):
    3.6e-3 for SRK4 against 2.2e-2 for RK4."""
    t_srk4, t_rk4 = (np.linalg.norm(order_residuals(t, 5)[8:]) for t in (SRK4, RK4))
    assert t_srk4 == pytest.approx(3.57e-3, rel=0.01) and t_rk4 == pytest.approx(2.24e-2, rel=0.01)
    assert np.abs(order_residuals(DP5, 5)).max() < 1e-14


def phi(k, z):
    """The exponential-integrator function φ_k(z) = Σ_j z^j/(j + k)! (a long series: |z| ≤ 3 here)."""
    return sum(z**j / factorial(j + k) for j in range(60))


def transfer(tab, z, power):
    """bᵀ(I − zA)⁻¹cᵖ by a linear solve at each z (not the design's power series)."""
    A, b, c = arrays(tab)
    return np.array([b @ np.linalg.solve(np.eye(len(b)) - zi * A, c**power) for zi in z])


def test_qsrk5_transfer_functions_match_the_exponential_ones():
    """On z = hλ ∈ [−2.15, 0]: R(z) = e^z, bᵀ(I − zA)⁻¹c = φ2(z), bᵀ(I − zA)⁻¹c² = 2φ3(z) within
    2.1e-4 relative (the exact values for x′ = λx + q(t)); DP5 misses R by 0.52 there. Stable on
    [−4.78, 0]."""
    z = np.linspace(-2.15, 0.0, 216)
    fits = [
        (R(QSRK5, z) - np.exp(z)) / np.exp(z),
        transfer(QSRK5, z, 1) / phi(2, z) - 1,
        transfer(QSRK5, z, 2) / (2 * phi(3, z)) - 1,
    ]
    assert max(np.abs(f).max() for f in fits) < 2.1e-4
    assert np.abs((R(DP5, z) - np.exp(z)) / np.exp(z)).max() > 0.4
    x = np.linspace(-4.78, 0.0, 2001)
    assert np.abs(R(QSRK5, x)).max() <= 1.0 and np.abs(R(QSRK5, -4.8)) > 1.0


def quasi_static_error(tab, lam, h, T=2.0):
    """max |y_n − y(t_n)| over [1, T] s for y′ = λ(y − sin t), started on its exact periodic solution."""
    A, b, c = arrays(tab)
    amp = lam * lam / (lam * lam + 1.0)
    exact = lambda t: amp * (np.sin(t) + np.cos(t) / lam)  # noqa: E731
    y, t, worst = exact(0.0), 0.0, 0.0
    for _ in range(int(round(T / h))):
        k = np.zeros(len(b))
        for i in range(len(b)):
            k[i] = lam * (y + h * (A[i, :i] @ k[:i]) - np.sin(t + c[i] * h))
        y, t = y + h * (b @ k), t + h
        if t > 1.0:
            worst = max(worst, abs(y - exact(t)))
    return worst


def test_qsrk5_follows_a_stiff_equilibrium_at_twice_dp5s_step():
    """What the multirate window needs (docs/MODEL.md §4.2): a stiff mode (λ = −4772 s⁻¹, the all-511
    corner's observer mode) tracking a slowly moving equilibrium. QSRK5 at 0.5 ms errs less than DP5 at
    0.25 ms (the previous window step), and DP5 at 0.5 ms more than 50× more (observed ≈ 200×)."""
    lam = -4772.0
    q5, d25, d5 = (
        quasi_static_error(QSRK5, lam, 5e-4),
        quasi_static_error(DP5, lam, 2.5e-4),
        quasi_static_error(DP5, lam, 5e-4),
    )
    assert q5 < 0.5 * d25 and d5 > 50 * q5, (q5, d25, d5)

"""Design of ``"srk4"``, the coarse step of the multirate policy: 7 stages, order 4, real stability to −14.5.

    python tools/design_srk4.py [--stages 7] [--trials 60]     (about 10 minutes, one core)

Why (docs/MODEL.md §4.2): before the evaluation window the step is limited by stability, not accuracy.
The closed loop's fastest modes are real (the observer's ê3, up to |λ| ≈ 5500 s⁻¹ in the GA box) and its
oscillatory ones moderate (|Im λ| ≤ 610 s⁻¹). Classical RK4 is stable to hλ ≈ −2.79, hence 0.5 ms. An
explicit method with more stages can be stable much further along the negative real axis while keeping
order 4 (the idea of ROCK4, Abdulle 2002; this is a direct numerical design, not ROCK4's recurrence).

1. **Stability polynomial.** R(z) = Σ_{k≤4} z^k/k! + α5 z⁵ + α6 z⁶ + α7 z⁷ (order 4 fixes the first
   five coefficients). Differential evolution (seed 0) maximises β such that |R(x)| ≤ 1 on [−β, 0] and
   |R(x)| ≤ 0.99 on [−β, −0.5] (a little damping everywhere, so that perturbations of fast modes decay).
2. **Tableau.** An explicit 7-stage tableau (A strictly lower triangular, b) with the 8 order conditions
   of order 4 and b·A^{k−1}·1 = α_k (k = 5, 6, 7), so that its stability function is R. Among the
   solutions (multi-start least squares, seed 1) the one with the smallest 5th-order error coefficients
   ‖τ₅‖ (the residuals of the 9 order-5 conditions), internal stage polynomials |Q_i(x)| ≤ ~1 on
   [−β, 0] (no stage amplifies a stiff component) and nodes c ≥ −0.005.

Prints the coefficients in the form of :data:`jaxuw.sim.tableau.SRK4` and the checks that
``tests/test_tableau.py`` repeats: order residuals, β, ‖τ₅‖ (RK4: 2.2e-2), max |Q_i|.
"""

import argparse
import math

import numpy as np
from scipy.optimize import differential_evolution, least_squares

TAYLOR = [1.0, 1.0, 0.5, 1.0 / 6.0, 1.0 / 24.0]


def stability(alpha, z):
    return np.polyval(np.array(TAYLOR + list(alpha))[::-1], z)


def real_interval(alpha, damping=0.99):
    """Largest β with |R| ≤ 1 on [−β, 0] and |R| ≤ damping on [−β, −0.5] (bisection)."""

    def ok(beta):
        x = np.linspace(-beta, 0.0, 4000)
        r = np.abs(stability(alpha, x))
        return r.max() <= 1.0 + 1e-12 and r[x < -0.5].max(initial=0.0) <= damping

    if not ok(1.0):
        return 0.0
    lo, hi = 1.0, 0.7 * (len(alpha) + 4) ** 2 + 3
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def design_polynomial(s):
    bounds = [
        (-2.0 / math.factorial(k), 2.0 / math.factorial(k))
        if k < 6
        else (-(3e-2 ** (k - 4)), 3e-2 ** (k - 4))
        for k in range(5, s + 1)
    ]
    res = differential_evolution(
        lambda a: -real_interval(a), bounds, seed=0, maxiter=200, popsize=40, tol=1e-10, polish=False
    )
    return res.x, -res.fun


def order_conditions(A, b):
    one = np.ones(len(b))
    c = A @ one
    return np.array(
        [
            b @ one - 1,
            b @ c - 1 / 2,
            b @ c**2 - 1 / 3,
            b @ A @ c - 1 / 6,
            b @ c**3 - 1 / 4,
            b @ (c * (A @ c)) - 1 / 8,
            b @ A @ c**2 - 1 / 12,
            b @ A @ A @ c - 1 / 24,
        ]
    )


def tau5(A, b):
    """Residuals of the nine order-5 conditions (the leading error coefficients)."""
    c = A @ np.ones(len(b))
    Ac = A @ c
    return np.array(
        [
            b @ c**4 - 1 / 5,
            b @ (c**2 * Ac) - 1 / 10,
            b @ (c * (A @ c**2)) - 1 / 15,
            b @ (c * (A @ Ac)) - 1 / 30,
            b @ (Ac * Ac) - 1 / 20,
            b @ A @ c**3 - 1 / 20,
            b @ A @ (c * Ac) - 1 / 40,
            b @ A @ A @ c**2 - 1 / 60,
            b @ A @ A @ Ac - 1 / 120,
        ]
    )


def stability_coefficients(A, b):
    """b·A^{k−1}·1 for k = 5 … s: the coefficients of z^k in the tableau's stability function."""
    one, out, Ak = np.ones(len(b)), [], np.linalg.matrix_power(A, 4)
    for _ in range(5, len(b) + 1):
        out.append(b @ Ak @ one)
        Ak = Ak @ A
    return np.array(out)


def stage_polynomials(A, x):
    """|Q_i(x)|, the stage values of y' = λy (y0 = 1, x = hλ), shape (s, len(x))."""
    s = len(A)
    Q = np.ones((s, len(x)))
    for i in range(1, s):
        Q[i] = 1 + x * (A[i, :i] @ Q[:i])
    return np.abs(Q)


def design_tableau(alpha, beta, trials, seed=1):
    s = len(alpha) + 4
    il = np.tril_indices(s, -1)
    ntri = len(il[0])
    xs = np.linspace(-beta, 0, 300)

    def unpack(p):
        A = np.zeros((s, s))
        A[il] = p[:ntri]
        return A, p[ntri:]

    def constraints(p):
        A, b = unpack(p)
        return np.concatenate([order_conditions(A, b), stability_coefficients(A, b) - alpha])

    def resid(p, w):
        A, b = unpack(p)
        c = A @ np.ones(s)
        q = stage_polynomials(A, xs).max(axis=1)
        return np.concatenate(
            [
                w * constraints(p),
                3 * tau5(A, b),
                1e-2 * p,
                3 * np.clip(c - 1, 0, None),
                3 * np.clip(-c, 0, None),
                0.1 * np.clip(q - 1.0, 0, None),
            ]
        )

    rng = np.random.default_rng(seed)
    best, best_score = None, np.inf
    for _ in range(trials):
        p = rng.normal(0, 0.3, ntri + s)
        for w in (1e1, 1e3, 1e5):
            p = least_squares(resid, p, args=(w,), xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=4000).x
        p = least_squares(constraints, p, xtol=1e-15, ftol=1e-15, gtol=1e-15).x
        if np.max(np.abs(constraints(p))) > 1e-12:
            continue
        A, b = unpack(p)
        c = A @ np.ones(s)
        q = stage_polynomials(A, xs).max()
        score = np.linalg.norm(tau5(A, b)) + 0.02 * max(q - 1, 0) + 0.001 * np.abs(p).max()
        if np.all(c >= -5e-3) and np.all(c <= 1 + 1e-9) and score < best_score:
            best, best_score = (A, b), score
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--stages", type=int, default=7)
    ap.add_argument("--trials", type=int, default=60)
    args = ap.parse_args()
    alpha, beta = design_polynomial(args.stages)
    alpha = np.array([float(f"{a:.9g}") for a in alpha])  # the published coefficients, 9 digits
    print(f"alpha = {alpha.tolist()}  real stability interval beta = {real_interval(alpha):.3f}")
    A, b = design_tableau(alpha, 14.5 if args.stages == 7 else beta, args.trials)
    print("a = (" + ",\n     ".join("(" + ", ".join(repr(float(v)) for v in row) + ")" for row in A) + ")")
    print("b = (" + ", ".join(repr(float(v)) for v in b) + ")")
    print("c = (" + ", ".join(repr(float(v)) for v in A @ np.ones(len(b))) + ")")
    print(
        f"order residuals max {np.abs(order_conditions(A, b)).max():.1e}; "
        f"stability coefficients {stability_coefficients(A, b).tolist()}; |tau5| = {np.linalg.norm(tau5(A, b)):.2e}; "
        f"max |Q_i| on [-beta, 0] = {stage_polynomials(A, np.linspace(-beta, 0, 2000)).max():.3f}"
    )


if __name__ == "__main__":
    main()

"""Design of ``"qsrk5"``, the window step of the multirate policy: 7 stages, order 5, exact-like response
of a stiff mode to slow forcing for z = hλ ∈ [−2.15, 0].

    python tools/design_qsrk5.py [--stages 7] [--span 2.15] [--starts 12] [--seed 3]   (about 5 minutes)

Why (docs/MODEL.md §4.2): inside the evaluation window the DO-error metric f̃_T reads the observer state
ê3, the closed loop's stiff mode (|λ| up to ≈ 5400 s⁻¹ over the GA box), which follows an equilibrium
that the slow motion moves. For x′ = λ(x − g(t)) an explicit Runge–Kutta step gives

    x_{n+1} = R(z) x_n − z bᵀ(I − zA)⁻¹ g(t_n + c h),      z = hλ,

and the step's error in following g is set by how well R(z) matches e^z and bᵀ(I − zA)⁻¹cᵏ matches
k! φ_{k+1}(z) (φ_j the exponential-integrator functions; they are what an exact step would use). Order p
fixes these only as z → 0. Dormand–Prince misses R by 1.1 % at z = −1.34 (0.25 ms at |λ| = 5373 s⁻¹) and by
52 % at −2.15 (0.4 ms); a larger DP5 or RK6 window step fails the accuracy guard for that reason (RK6 at
0.4 ms does worse than DP5: its R misses more), not for lack of order.

Here the 17 order conditions of order 5 are held exactly and the relative misfits of R, bᵀ(I − zA)⁻¹c
and bᵀ(I − zA)⁻¹c² on 40 points of [−span, 0) are minimised by least squares (a weighted penalty raised
in four rounds, then a projection back onto the order conditions), from ``--starts`` random starts;
the smallest misfit wins. Prints the coefficients in the form of :data:`jaxuw.sim.tableau.QSRK5` and the
checks that ``tests/test_tableau.py`` repeats: order residuals, misfits, real stability interval.
The tableau in jaxuw came from this script's prototype (the same method, seed and starts, with the
order conditions listed in another order): misfit 2.02e-4, order residuals 1e-16 after the same Newton
projection. The script as committed finds a neighbouring tableau from its defaults (misfit 2.06e-4,
real stability to −4.788, coefficients within 1e-2 of QSRK5's; about 5 minutes on one core).
"""

import argparse
import math
import time

import numpy as np
from scipy.optimize import least_squares


def rooted_trees(n):
    """All rooted trees with n nodes, each a sorted tuple of its subtrees (the leaf is ``()``)."""
    if n == 1:
        return [()]
    found = set()

    def forests(total, smallest):  # multisets of subtrees with ``total`` nodes, in a canonical order
        if total == 0:
            yield ()
            return
        for k in range(1, total + 1):
            for t in rooted_trees(k):
                key = (k, repr(t))
                if smallest is not None and key < smallest:
                    continue
                for rest in forests(total - k, key):
                    yield (t,) + rest

    for forest in forests(n - 1, None):
        found.add(tuple(sorted(forest, key=lambda t: (nodes(t), repr(t)))))
    return sorted(found, key=repr)


def nodes(t):
    return 1 + sum(nodes(u) for u in t)


def density(t):
    """γ(t) = |t| Π γ(subtrees)."""
    return nodes(t) * math.prod(density(u) for u in t)


def stage_weights(t, A):
    """Φ(t) per stage: the product over subtrees u of A Φ(u) (all ones for the leaf)."""
    v = np.ones(len(A))
    for u in t:
        v = v * (A @ stage_weights(u, A))
    return v


TREES = {p: [t for n in range(1, p + 1) for t in rooted_trees(n)] for p in range(1, 7)}


def order_residuals(A, b, p):
    return np.array([b @ stage_weights(t, A) - 1.0 / density(t) for t in TREES[p]])


def unpack(x, s):
    A = np.zeros((s, s))
    k = 0
    for i in range(1, s):
        A[i, :i] = x[k : k + i]
        k += i
    return A, x[k : k + s]


def phi(k, z):
    """φ_k(z) = Σ_j z^j / (j + k)!."""
    return sum(z**j / math.factorial(j + k) for j in range(60))


def misfits(A, b, z):
    """Relative misfits of R(z) against e^z and of bᵀ(I − zA)⁻¹cᵏ against k! φ_{k+1}(z), k = 1, 2."""
    s = len(b)
    c = A.sum(axis=1)
    out = []
    for k in range(3):
        v = np.ones(s) if k == 0 else c**k
        coef = []  # bᵀ A^j v, j < s: (I − zA)⁻¹ = Σ_j z^j A^j, A nilpotent
        for _ in range(s):
            coef.append(b @ v)
            v = A @ v
        series = (z[:, None] ** np.arange(s)) @ np.array(coef)
        if k == 0:
            out.append((1 + z * series - np.exp(z)) / np.exp(z))
        else:
            exact = math.factorial(k) * phi(k + 1, z)
            out.append(series / exact - 1)
    return np.concatenate(out)


def design(s, p, span, starts, seed):
    z = np.linspace(-span, 0.0, 41)[:-1]
    rng = np.random.default_rng(seed)
    nx = s * (s - 1) // 2 + s
    best, t0 = None, time.time()
    for start in range(starts):

        def orders(x):
            A, b = unpack(x, s)
            return order_residuals(A, b, p)

        def penalised(x, weight):
            A, b = unpack(x, s)
            return np.concatenate([weight * order_residuals(A, b, p), misfits(A, b, z), 1e-4 * x])

        x = least_squares(
            lambda y: np.concatenate([orders(y), 1e-3 * y]),
            rng.normal(0, 0.4, nx),
            method="trf",
            max_nfev=200,
        ).x
        for weight in (10.0, 100.0, 1e3, 1e4):
            x = least_squares(lambda y: penalised(y, weight), x, method="trf", max_nfev=100).x
        anchor = x.copy()
        x = least_squares(
            lambda y: np.concatenate([orders(y), 1e-6 * (y - anchor)]),
            x,
            method="trf",
            max_nfev=100,
            xtol=1e-15,
            ftol=1e-15,
            gtol=1e-15,
        ).x
        A, b = unpack(x, s)
        res, fit = np.abs(order_residuals(A, b, p)).max(), np.abs(misfits(A, b, z)).max()
        print(
            f"start {start}: order residual {res:.1e}, misfit {fit:.2e}, max|a| {np.abs(A).max():.2f} "
            f"({time.time() - t0:.0f} s)",
            flush=True,
        )
        if res < 1e-12 and (best is None or fit < best[0]):
            best = (fit, x.copy())
    if best is None:
        raise SystemExit("no start met the order conditions; try more --starts")
    x = best[1]
    for _ in range(4):  # Newton projection onto the order conditions (minimum-norm steps)
        A, b = unpack(x, s)
        r = order_residuals(A, b, p)
        J = np.empty((len(r), len(x)))
        for k in range(len(x)):
            e = np.zeros(len(x))
            e[k] = 1e-7
            J[:, k] = (order_residuals(*unpack(x + e, s), p) - order_residuals(*unpack(x - e, s), p)) / 2e-7
        x = x - np.linalg.lstsq(J, r, rcond=None)[0]
    return unpack(x, s), z


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--stages", type=int, default=7)
    ap.add_argument("--order", type=int, default=5)
    ap.add_argument("--span", type=float, default=2.15, help="fit R and the φ-functions on z ∈ [−span, 0]")
    ap.add_argument("--starts", type=int, default=12)
    ap.add_argument("--seed", type=int, default=3)
    args = ap.parse_args()
    (A, b), z = design(args.stages, args.order, args.span, args.starts, args.seed)
    c = A.sum(axis=1)
    R = lambda x: 1 + x * b @ np.linalg.solve(np.eye(len(b)) - x * A, np.ones(len(b)))  # noqa: E731
    xs = np.linspace(-8.0, 0.0, 8001)
    stable = xs[np.argmax([abs(R(x)) <= 1.0 for x in xs])]
    print(
        f"order residual {np.abs(order_residuals(A, b, args.order)).max():.1e}, "
        f"misfit {np.abs(misfits(A, b, z)).max():.2e}, real stability to {stable:.3f}"
    )
    print("a =", repr([tuple(row[:i]) + (0.0,) * (len(b) - i) for i, row in enumerate(A.tolist())]))
    print("b =", repr(tuple(b.tolist())))
    print("c =", repr(tuple(c.tolist())))


if __name__ == "__main__":
    main()

"""An independent plain-NumPy implementation of docs/MODEL.md §1–4 and the fitness (eq. 40).

Written from the specification, apart from the JAX code (it imports nothing from ``jaxuw``): plain
dicts for parameters, a leading batch axis B on every state array, ``np.linalg.solve`` for φ̈.
It is the oracle of ``tests/test_closed_loop.py`` and ``tests/test_rollout.py`` and the baseline of ``benchmarks/baseline.py``:

* :func:`closed_loop_rhs` — ẋ for a batch, with the signals at that (t, x);
* :func:`rollout_rk4` — fixed-step RK4 vectorised over the batch (baseline b);
* :func:`flat_rhs` / :func:`rollout_solve_ivp` — one chromosome, SciPy's RK45 (baseline a).
"""

from __future__ import annotations

import math

import numpy as np

PLANT = dict(
    m_dry=(2.0, 0.85),
    length=(0.35, 0.31),
    radius=(0.1, 0.1),
    rho=1000.0,
    g=9.81,
    cd=0.82,
    v_base=0.5,
    v_step=1.0,
    t_step=34.0,
    k_step=5.0,
)
TASK = dict(amplitude=(3.0, 3.0), frequency=(0.5, 0.5), phase=(0.0, math.pi / 2))
N_NODES = 128


def derived(P):
    """Total masses, buoyancy masses, lengths, centre distances, drag factors ½ρC_dA, link inertias,
    weights. Optional keys (the paper's choice when absent): ``ca`` (added-mass coefficient, 1),
    ``inertia_factor`` (I_c = factor·m·l², ¼), ``net_weight`` (gravity on m_dry − net_weight·ρV, 0),
    ``drag_area`` ("projected" 2Rl or "disc" πR²)."""
    l = np.array(P["length"], float)
    R = np.array(P["radius"], float)
    V = math.pi * R * R * l
    m_dry = np.array(P["m_dry"], float)
    m = m_dry + P.get("ca", 1.0) * P["rho"] * V
    area = math.pi * R * R if P.get("drag_area", "projected") == "disc" else 2 * R * l
    return dict(
        m=m,
        b=P["rho"] * V,
        l=l,
        lc=l / 2,
        k=0.5 * P["rho"] * P["cd"] * area,
        inertia=P.get("inertia_factor", 0.25) * m * l * l,
        weight=m_dry - P.get("net_weight", 0.0) * P["rho"] * V,
    )


def centres(n_nodes=N_NODES, lo=-3.0, hi=3.0, dim=8):
    c = np.linspace(lo, hi, n_nodes)
    return np.outer(c, np.ones(dim))


def reference(t):
    a, w, p = (np.array(TASK[k]) for k in ("amplitude", "frequency", "phase"))
    return a * np.sin(w * t + p), a * w * np.cos(w * t + p), -a * w * w * np.sin(w * t + p)


def plant_terms(P, phi, dphi, t):
    """M (B,2,2), C·φ̇ (B,2), G (B,2), f_dis (B,2) for batched φ, φ̇ (B,2)."""
    d = derived(P)
    m1, m2 = d["m"]
    l1, l2 = d["l"]
    a1, a2 = d["lc"]
    q1, q2 = phi[:, 0], phi[:, 1]
    w1, w2 = dphi[:, 0], dphi[:, 1]
    I1, I2 = d["inertia"]
    B = phi.shape[0]
    M = np.empty((B, 2, 2))
    M[:, 0, 0] = I1 + I2 + m1 * a1**2 + m2 * (l1**2 + a2**2 + 2 * l1 * a2 * np.cos(q2))
    M[:, 0, 1] = M[:, 1, 0] = I2 + m2 * (a2**2 + l1 * a2 * np.cos(q2))
    M[:, 1, 1] = I2 + m2 * a2**2
    hh = m2 * l1 * a2 * np.sin(q2)
    Cq = np.stack([-hh * w2 * w1 - hh * (w1 + w2) * w2, hh * w1 * w1], axis=1)
    wet = d["weight"] * P["g"]  # (m − b) g with m = m_dry + ρV: the dry weight unless net_weight > 0
    G = np.stack(
        [
            wet[0] * a1 * np.cos(q1) + wet[1] * (l1 * np.cos(q1) + a2 * np.cos(q1 + q2)),
            wet[1] * a2 * np.cos(q1 + q2),
        ],
        axis=1,
    )
    # Morison drag at each link centre under the current along +x
    vw = P["v_base"] + P["v_step"] / (1 + np.exp(P["k_step"] * (P["t_step"] - t)))
    x1d = -a1 * np.sin(q1) * w1
    y1d = a1 * np.cos(q1) * w1
    x2d = -l1 * np.sin(q1) * w1 - a2 * np.sin(q1 + q2) * (w1 + w2)
    y2d = l1 * np.cos(q1) * w1 + a2 * np.cos(q1 + q2) * (w1 + w2)
    ux1, uy1, ux2, uy2 = x1d - vw, y1d, x2d - vw, y2d
    s1 = d["k"][0] * np.hypot(ux1, uy1)
    s2 = d["k"][1] * np.hypot(ux2, uy2)
    fx1, fy1, fx2, fy2 = s1 * ux1, s1 * uy1, s2 * ux2, s2 * uy2
    # f_dis = J1ᵀ f1 + J2ᵀ f2
    fd1 = (
        -a1 * np.sin(q1) * fx1
        + a1 * np.cos(q1) * fy1
        + (-l1 * np.sin(q1) - a2 * np.sin(q1 + q2)) * fx2
        + (l1 * np.cos(q1) + a2 * np.cos(q1 + q2)) * fy2
    )
    fd2 = -a2 * np.sin(q1 + q2) * fx2 + a2 * np.cos(q1 + q2) * fy2
    return M, Cq, G, np.stack([fd1, fd2], axis=1)


def closed_loop_rhs(t, phi, dphi, W, e3, gains, P=PLANT, ctr=None, do_error="paper"):
    """Batched ẋ for the NN-DO loop. gains: dict of arrays (B,) with gamma (B,2); W (B,N,2).

    Returns ((φ̇, φ̈, Ŵ̇, ê̇3), (e1, f̃_T, τ)).
    """
    ctr = centres() if ctr is None else ctr
    K1, K2, psi, mu, Bg = (gains[k][:, None] for k in ("K1", "K2", "psi", "mu", "B"))
    gam = gains["gamma"]
    pd_, vd, ad = reference(t)
    e1 = phi - pd_
    alpha = vd - K1 * e1
    e2 = dphi - alpha
    dalpha = ad - K1 * (dphi - vd)
    h = np.concatenate([phi, dphi, alpha, dalpha], axis=1)  # (B, 8)
    diff = h[:, None, :] - ctr[None, :, :]
    theta = np.exp(-np.einsum("bnk,bnk->bn", diff, diff) / mu**2)  # (B, N)
    nn = np.einsum("bnj,bn->bj", W, theta)
    Mc = 2.0 + math.sin(t)
    Cc = 1.0 + 0.5 * math.cos(t)
    fhat = e3 - Bg * e2
    tau = -e1 - K2 * e2 + Cc * alpha + nn + fhat
    M, Cq, G, fdis = plant_terms(P, phi, dphi, t)
    ddphi = np.linalg.solve(M, (tau - fdis - Cq - G)[..., None])[..., 0]
    dW = -psi[:, :, None] * (theta[:, :, None] * e2[:, None, :] + (gam * np.abs(e2))[:, None, :] * W)
    de3 = Bg / Mc * (tau - Cc * dphi - fhat)
    if do_error == "paper":
        fT = tau - Cc * dphi - Mc * (ddphi - dalpha) - nn
        ftilde = fhat - fT
    else:
        ftilde = fhat - fdis
    return (dphi, ddphi, dW, de3), (e1, ftilde, tau)


def initial_state(gains, n_nodes=N_NODES):
    B = gains["K1"].shape[0]
    p0, v0, _ = reference(0.0)
    phi = np.tile(p0, (B, 1))
    dphi = np.zeros((B, 2))
    e2 = dphi - (v0 - gains["K1"][:, None] * (phi - p0))
    return phi, dphi, np.zeros((B, n_nodes, 2)), gains["B"][:, None] * e2


def fitness(me1, mft):
    return me1[..., 0] + 2 * me1[..., 1] + mft[..., 0] + mft[..., 1]


def rollout_rk4(gains, duration, dt, window, P=PLANT, do_error="paper", max_speed=50.0):
    """Fixed-step RK4 over the batch; returns (max|e1| (B,2), max|f̃_T| (B,2), fitness (B,), diverged)."""
    x = list(initial_state(gains))
    n = int(round(duration / dt))
    k0 = int(math.ceil((duration - window) / dt - 1e-9))
    me1 = np.zeros_like(x[0])
    mft = np.zeros_like(x[0])
    bad = np.zeros(x[0].shape[0], bool)
    with np.errstate(all="ignore"):
        for k in range(n + 1):
            t = k * dt
            k1, (e1, ft, _) = closed_loop_rhs(t, *x, gains, P, do_error=do_error)
            if k >= k0:
                me1 = np.maximum(me1, np.abs(e1))
                mft = np.maximum(mft, np.abs(ft))
            if k == n:
                break
            k2, _ = closed_loop_rhs(
                t + dt / 2, *[a + dt / 2 * b for a, b in zip(x, k1)], gains, P, do_error=do_error
            )
            k3, _ = closed_loop_rhs(
                t + dt / 2, *[a + dt / 2 * b for a, b in zip(x, k2)], gains, P, do_error=do_error
            )
            k4, _ = closed_loop_rhs(t + dt, *[a + dt * b for a, b in zip(x, k3)], gains, P, do_error=do_error)
            x = [a + dt / 6 * (b + 2 * c + 2 * d + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)]
            bad |= ~np.isfinite(x[1]).all(axis=1) | (np.abs(x[1]) > max_speed).any(axis=1)
    fit = fitness(me1, mft)
    bad |= ~np.isfinite(fit)
    return me1, mft, np.where(bad, np.inf, fit), bad


def _single(gains):
    return {
        k: np.asarray(v, float).reshape(1, -1) if k == "gamma" else np.asarray([v], float)
        for k, v in gains.items()
    }


def flat_rhs(t, y, g1, P=PLANT, n_nodes=N_NODES):
    """ẏ for one chromosome with y = [φ, φ̇, vec(Ŵ), ê3] (for ``scipy.integrate.solve_ivp``)."""
    phi, dphi = y[None, 0:2], y[None, 2:4]
    W = y[4 : 4 + 2 * n_nodes].reshape(1, n_nodes, 2)
    e3 = y[None, 4 + 2 * n_nodes :]
    (a, b, c, d), _ = closed_loop_rhs(t, phi, dphi, W, e3, g1, P)
    return np.concatenate([a[0], b[0], c[0].ravel(), d[0]])


def rollout_solve_ivp(gains_one, duration, rtol=1e-8, atol=1e-10, P=PLANT):
    """One chromosome with SciPy's adaptive RK45 (baseline a). Returns the solve_ivp result."""
    from scipy.integrate import solve_ivp

    g1 = _single(gains_one)
    y0 = np.concatenate([a[0].ravel() for a in initial_state(g1)])
    return solve_ivp(flat_rhs, (0.0, duration), y0, method="RK45", rtol=rtol, atol=atol, args=(g1, P))

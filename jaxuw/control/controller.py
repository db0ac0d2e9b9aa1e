"""The controller: adaptive RBF neural network with a disturbance observer (paper §3, docs/MODEL.md §3).

Single-instance pure functions, one per equation; shapes for n joints and N RBF nodes:
e1, e2, α, α̇, τ, f̂_T, ê3 ∈ Rⁿ; h ∈ R^{4n}; Θ ∈ R^N; centres ∈ R^{N×4n}. The per-joint equations
(7–9, 17–22 and the coefficients of 14) are element-wise: the generic path calls them on (n,) arrays,
the fused step of :mod:`jaxuw.sim.kernel` on one joint's scalars.

The weights are stored joint-major, ``W`` of shape (n, N) = Ŵᵀ: row j is the paper's column Ŵ_j.
(With the long axis N minor, XLA vectorises the adaptive law over the nodes; with Ŵ's (N, n) layout
the minor axis would have length 2.)
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from jaxuw.config.controller import Controller
from jaxuw.config.params import Gains, PDGains
from jaxuw.model.numerics import sincos
from jaxuw.model.task import Reference


class NNDOState(NamedTuple):
    """The controller's own state: NN weights W = Ŵᵀ (n, N) and the observer's internal state ê3 (n,)."""

    W: jnp.ndarray
    e3hat: jnp.ndarray


class TrackingErrors(NamedTuple):
    e1: jnp.ndarray  # φ − φ_d                         (eq. 7)
    alpha: jnp.ndarray  # −K1 e1 + φ̇_d                  (eq. 8)
    e2: jnp.ndarray  # φ̇ − α                           (eq. 9)
    dalpha: jnp.ndarray  # −K1 (φ̇ − φ̇_d) + φ̈_d (exact, φ̇ is measured)


def rbf_centres(ctrl: Controller, n_links: int) -> np.ndarray:
    """Centres o_i of the RBF nodes, shape (N, 4n), computed on the host (docs/MODEL.md §3 decision).

    ``diagonal``: o_i = c_i (1, …, 1), c_i = linspace(low, high, N) — Liu Jinkun's textbook layout.
    ``grid``: N points spread evenly (by index) over the tensor grid with 3 levels per coordinate
    (low, mid, high): 3^{4n} points, every s-th one taken, s ≤ 3^{4n}/N coprime with 3.
    ``halton``: points 1..N of the Halton sequence (bases: the first 4n primes) scaled to the box.
    ``random``: uniform in [low, high]^{4n}, seeded by ``centre_seed``.
    """
    n, d, lo, hi = ctrl.n_nodes, 4 * n_links, ctrl.centre_low, ctrl.centre_high
    if ctrl.centres == "diagonal":
        return np.repeat(np.linspace(lo, hi, n)[:, None], d, axis=1)
    if ctrl.centres == "grid":
        levels = 3
        while levels**d < n:
            levels += 1
        vals = np.linspace(lo, hi, levels)
        stride = levels**d // n
        while np.gcd(stride, levels) != 1:  # coprime, so that every coordinate varies
            stride -= 1
        flat = np.arange(n) * stride
        idx = flat[:, None] // levels ** np.arange(d)[None, :] % levels
        return vals[idx]
    if ctrl.centres == "halton":
        primes = [p for p in range(2, 1000) if all(p % q for q in range(2, int(p**0.5) + 1))][:d]
        pts = np.empty((n, d))
        for k, base in enumerate(primes):
            for i in range(n):
                f, r, j = 1.0, 0.0, i + 1
                while j > 0:
                    f /= base
                    r += f * (j % base)
                    j //= base
                pts[i, k] = r
        return lo + (hi - lo) * pts
    if ctrl.centres == "random":
        return np.random.default_rng(ctrl.centre_seed).uniform(lo, hi, (n, d))
    raise ValueError(f"controller.centres: unknown layout {ctrl.centres!r}")


def nominal_model(ctrl: Controller, t):
    """Known nominal model (paper §5): M_c = (2 + sin t) I, C_c = (1 + 0.5 cos t) I; returns scalars."""
    s, c = sincos(t)
    return ctrl.mc_offset + ctrl.mc_amplitude * s, ctrl.cc_offset + ctrl.cc_amplitude * c


def position_error(ref: Reference, phi):
    """e1 = φ − φ_d (eq. 7), the tracking error of every controller."""
    return phi - ref.phi


def tracking_errors(gains: Gains, ref: Reference, phi, dphi) -> TrackingErrors:
    """e1 = φ − φ_d (7), α = −K1 e1 + φ̇_d (8), e2 = φ̇ − α (9), α̇ = −K1(φ̇ − φ̇_d) + φ̈_d."""
    e1 = position_error(ref, phi)
    alpha = -gains.K1 * e1 + ref.dphi
    return TrackingErrors(e1, alpha, dphi - alpha, -gains.K1 * (dphi - ref.dphi) + ref.ddphi)


def rbf_input(phi, dphi, alpha, dalpha) -> list:
    """The network's input h = [φ, φ̇, α, α̇] (docs/MODEL.md §3.2: 4n values for n joints) as a list of the
    joints' values in that order; each argument is an (n,) array or a sequence of n per-joint values
    (the fused step's scalars). ``len(h)`` is the 4n of :func:`rbf_basis_diagonal`."""
    return [*phi, *dphi, *alpha, *dalpha]


def observer_gain_function(gains: Gains, e2):
    """Φ(e2) = B e2, the observer's gain function (eq. 19): f̂_T = ê3 − Φ(e2), and ê3(0) = Φ(e2(0)) so
    that f̂_T(0) = 0 [decision, docs/MODEL.md §3]."""
    return gains.B * e2


def rbf_basis(h, centres, mu):
    """Θ_i(h) = exp(−‖h − o_i‖² / μ²), i = 1..N (eq. 13). h: (4n,), centres: (N, 4n) → (N,)."""
    d2 = jnp.sum((h[None, :] - centres) ** 2, axis=-1)
    return jnp.exp(-d2 / mu**2)


def rbf_input_sums(h):
    """(Σ_k h_k, Σ_k h_k²) of the network input, summed in the order of ``h`` (a sequence of 4n
    values or arrays): what :func:`rbf_basis_diagonal` needs of h."""
    total, squares = h[0], h[0] * h[0]
    for v in h[1:]:
        total, squares = total + v, squares + v * v
    return total, squares


def rbf_basis_diagonal(h_sum, h_sq, c, inv_mu2, n_inputs: int):
    """Eq. 13 for the ``diagonal`` layout o_i = c_i (1, …, 1), without the (N, 4n) distance array:
    ‖h − c_i 1‖² = ‖h‖² − 2 c_i Σh + 4n c_i², so Θ_i = exp(−(‖h‖² − 2 c_i Σh + 4n c_i²)/μ²).

    ``h_sum``, ``h_sq``: :func:`rbf_input_sums`; c: (N,); ``inv_mu2`` = 1/μ² (computed once per rollout);
    ``n_inputs`` = 4n. Equals :func:`rbf_basis` up to rounding (tested to 1e-13 relative). → (N,).
    """
    return jnp.exp(-(h_sq - 2.0 * c * h_sum + n_inputs * c * c) * inv_mu2)


def adaptive_law_coefficients(psi, gamma, e2):
    """(a_j, b_j) of eq. 14 written as dŴ_j/dt = a_j Θ + b_j Ŵ_j: a_j = −ψ e2,j, b_j = −ψ γ_j |e2,j|
    (element-wise over joints)."""
    return -psi * e2, -psi * gamma * jnp.abs(e2)


def adaptive_law(gains: Gains, theta, e2, W):
    """dŴ_j/dt = −ψ [Θ(h) e2,j + γ_j |e2,j| Ŵ_j], one row of W = Ŵᵀ per joint (eq. 14). Returns (n, N)."""
    a, b = adaptive_law_coefficients(gains.psi, jnp.asarray(gains.gamma), e2)
    return a[:, None] * theta[None, :] + b[:, None] * W


def project_weights(W, bound):
    """Ŵ_j ← Ŵ_j · min(1, bound / ‖Ŵ_j‖₂) for each joint's row of W = Ŵᵀ (n, N): the projection of bounded
    adaptation onto the ball ‖Ŵ_j‖₂ ≤ bound (not in the paper: the sampled loop applies it after each
    Euler step of eq. 14 where ``controller.weight_bound`` is set). A row inside the ball is kept bit for
    bit (its factor is 1)."""
    norm = jnp.sqrt(jnp.sum(W * W, axis=-1, keepdims=True))
    return W * jnp.minimum(1.0, bound / jnp.maximum(norm, jnp.finfo(W.dtype).tiny))


def disturbance_observer(gains: Gains, e3hat, e2):
    """Estimate f̂_T = ê3 − Φ(e2), Φ(e2) = B e2 (eqs. 17, 19; :func:`observer_gain_function`)."""
    return e3hat - observer_gain_function(gains, e2)


def disturbance_observer_dynamics(gains: Gains, mc, cc, tau, dphi, fhat):
    """dê3/dt = B M_c⁻¹ (τ − C_c φ̇ − f̂_T) (eqs. 18, 20) for scalar M_c, C_c."""
    return gains.B / mc * (tau - cc * dphi - fhat)


def control_law(gains: Gains, cc, err: TrackingErrors, nn_output, fhat):
    """τ = −e1 − K2 e2 + C_c α + Ŵᵀ Θ(h) + f̂_T (eq. 22)."""
    return -err.e1 - gains.K2 * err.e2 + cc * err.alpha + nn_output + fhat


def observer_error(do_error: str, fhat, tau, cc, mc, dphi, ddphi, dalpha, nn_output, f_dis):
    """The DO estimation error f̃_T (docs/MODEL.md §3), element-wise over joints.

    ``do_error = "paper"``: f̃_T = f̂_T − f_T with f_T = τ − C_c φ̇ − M_c ė2 − ŴᵀΘ (eq. 15, Ŵ standing
    for W) and ė2 = φ̈ − α̇ from the plant's true acceleration; ``"drag"``: f̃_T = f̂_T − f_dis."""
    if do_error == "paper":
        return fhat - (tau - cc * dphi - mc * (ddphi - dalpha) - nn_output)
    return fhat - f_dis


def pd_control(pd: PDGains, e1, de1):
    """PD baseline (paper §5): τ = −Kp e1 − Kv ė1."""
    return -pd.Kp * e1 - pd.Kv * de1

"""The plant: rigid-body dynamics of the planar 2-link arm in water (docs/MODEL.md §1).

All functions are pure, single-instance and dtype-preserving; ``vmap`` them at the edge.
Shapes: φ, φ̇ ∈ R², matrices 2×2. Joint 1 is at the origin, gravity acts along −y.

.. math:: M(φ) \\ddot φ + C(φ, \\dot φ) \\dot φ + G(φ) = τ − f_{dis}      \\qquad (4)
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from jaxuw.params import Current, Plant


class MassProperties(NamedTuple):
    """Derived link masses (eqs. 1, 29): total m = m_dry + m_a, buoyancy mass b = ρV, lc = l/2."""

    m: jnp.ndarray  # total (dry + added) mass, kg
    b: jnp.ndarray  # buoyancy mass ρV, kg
    l: jnp.ndarray  # length, m
    lc: jnp.ndarray  # centre-of-mass distance, m
    area: jnp.ndarray  # drag area A (2 R l, or π R² with drag_area = "disc"), m²
    m_dry: jnp.ndarray  # dry mass, kg
    weight: jnp.ndarray  # gravitational mass w = m_dry − net_weight · b, kg (what gravity acts on)
    inertia: jnp.ndarray  # link inertia about its centre I_c = inertia_factor · m l², kg m²


def mass_properties(plant: Plant) -> MassProperties:
    """V_i = π R_i² l_i, m_a,i = C_a ρ V_i (eq. 29), b_i = ρ V_i (eq. 1), A_i = 2 R_i l_i (or π R_i²),
    w_i = m_r,i − net_weight · b_i, I_c,i = inertia_factor · m_i l_i² (eq. 30: ¼).

    The one place the derived link quantities are computed (the closed form, :mod:`jaxuw.model.nlink` and
    the fused kernel all use it)."""
    l = jnp.asarray(plant.length)
    r = jnp.asarray(plant.radius)
    vol = jnp.pi * r**2 * l
    b = plant.rho * vol
    m_dry = jnp.asarray(plant.m_dry)
    m = m_dry + plant.ca * b
    area = jnp.pi * r**2 if plant.drag_area == "disc" else 2.0 * r * l
    return MassProperties(m=m, b=b, l=l, lc=0.5 * l, area=area, m_dry=m_dry,
                          weight=m_dry - plant.net_weight * b, inertia=plant.inertia_factor * m * l**2)


def inertia_matrix(plant: Plant, phi):
    """M(φ), eq. 30 with link inertia I_c,i = κ m_i l_i² about the centre of mass (κ =
    ``inertia_factor``; the printed eq. 30 has κ = ¼).

    M11 = m1 lc1² + m2(l1² + lc2² + 2 l1 lc2 cos φ2) + I_c1 + I_c2
    M12 = M21 = m2(lc2² + l1 lc2 cos φ2) + I_c2,   M22 = m2 lc2² + I_c2
    """
    if uses_generic_model(plant):
        from jaxuw.model import nlink

        return nlink.inertia_matrix(plant, phi)
    mp = mass_properties(plant)
    m1, m2 = mp.m[0], mp.m[1]
    l1 = mp.l[0]
    lc1, lc2 = mp.lc[0], mp.lc[1]
    c2 = jnp.cos(phi[1])
    m22 = m2 * lc2**2 + mp.inertia[1]
    m12 = m22 + m2 * l1 * lc2 * c2
    m11 = m1 * lc1**2 + mp.inertia[0] + m2 * (l1**2 + 2.0 * l1 * lc2 * c2) + m22
    return jnp.stack([jnp.stack([m11, m12]), jnp.stack([m12, m22])])


def coriolis_matrix(plant: Plant, phi, dphi):
    """C(φ, φ̇), eq. 31, h = m2 l1 lc2 sin φ2: C = [[−h φ̇2, −h(φ̇1+φ̇2)], [h φ̇1, 0]] (n links:
    :func:`jaxuw.model.nlink.coriolis_matrix`)."""
    if uses_generic_model(plant):
        from jaxuw.model import nlink

        return nlink.coriolis_matrix(plant, phi, dphi)
    mp = mass_properties(plant)
    h = mp.m[1] * mp.l[0] * mp.lc[1] * jnp.sin(phi[1])
    zero = jnp.zeros_like(h)
    return jnp.stack([jnp.stack([-h * dphi[1], -h * (dphi[0] + dphi[1])]), jnp.stack([h * dphi[0], zero])])


def gravity_vector(plant: Plant, phi):
    """G(φ), gravity minus buoyancy [docs/MODEL.md decision: consistent form of the printed G].

    G1 = g[(m1 − b1) lc1 + (m2 − b2) l1] cos φ1 + g (m2 − b2) lc2 cos(φ1 + φ2)
    G2 = g (m2 − b2) lc2 cos(φ1 + φ2)

    With docs/MODEL.md's definitions m_i − b_i = m_r,i (the dry mass: buoyancy cancels the added
    mass), so the weights are taken as m_r,i g directly; the added-mass coefficient C_a (``ca``) then
    changes only M, as an added *inertia* should, and the paper's C_a = 1 gives the printed form.
    ``net_weight = 1`` uses the net weight (m_r,i − ρV_i) g instead (w_i of :func:`mass_properties`).
    For n links: :func:`jaxuw.model.nlink.gravity_vector`.
    """
    if uses_generic_model(plant):
        from jaxuw.model import nlink

        return nlink.gravity_vector(plant, phi)
    mp = mass_properties(plant)
    w1, w2 = plant.g * mp.weight[0], plant.g * mp.weight[1]
    g2 = w2 * mp.lc[1] * jnp.cos(phi[0] + phi[1])
    g1 = (w1 * mp.lc[0] + w2 * mp.l[0]) * jnp.cos(phi[0]) + g2
    return jnp.stack([g1, g2])


def potential_energy(plant: Plant, phi):
    """U(φ) with G = ∂U/∂φ: heights of the centres of mass weighted by w_i g (w_i = m_r,i by default)."""
    if uses_generic_model(plant):
        from jaxuw.model import nlink

        return nlink.potential_energy(plant, phi)
    mp = mass_properties(plant)
    y1 = mp.lc[0] * jnp.sin(phi[0])
    y2 = mp.l[0] * jnp.sin(phi[0]) + mp.lc[1] * jnp.sin(phi[0] + phi[1])
    return plant.g * (mp.weight[0] * y1 + mp.weight[1] * y2)


def kinetic_energy(plant: Plant, phi, dphi):
    """T = ½ φ̇ᵀ M(φ) φ̇."""
    return 0.5 * dphi @ inertia_matrix(plant, phi) @ dphi


def link_jacobians(plant: Plant, phi):
    """Jacobians of the link-centre velocities, v_r,i = J_i φ̇ (docs/MODEL.md §1, corrected signs).

    J1 = [[−lc1 s1, 0], [lc1 c1, 0]],
    J2 = [[−l1 s1 − lc2 s12, −lc2 s12], [l1 c1 + lc2 c12, lc2 c12]].  Returns shape (2, 2, 2);
    for n links :func:`jaxuw.model.nlink.centre_jacobians`, shape (n, 2, n).
    """
    if uses_generic_model(plant):
        from jaxuw.model import nlink

        return nlink.centre_jacobians(plant, phi)
    mp = mass_properties(plant)
    s1, c1 = jnp.sin(phi[0]), jnp.cos(phi[0])
    s12, c12 = jnp.sin(phi[0] + phi[1]), jnp.cos(phi[0] + phi[1])
    z = jnp.zeros_like(s1)
    j1 = jnp.stack([jnp.stack([-mp.lc[0] * s1, z]), jnp.stack([mp.lc[0] * c1, z])])
    j2 = jnp.stack(
        [
            jnp.stack([-mp.l[0] * s1 - mp.lc[1] * s12, -mp.lc[1] * s12]),
            jnp.stack([mp.l[0] * c1 + mp.lc[1] * c12, mp.lc[1] * c12]),
        ]
    )
    return jnp.stack([j1, j2])


def water_current(current: Current, t):
    """v_w(t) ∈ R² (paper Fig. 5): b + s/(1 + exp(k(t_s − t))) + a sin(ωt) along ``direction``."""
    speed = (
        current.base
        + current.step / (1.0 + jnp.exp(current.steepness * (current.step_time - t)))
        + current.oscillation_amplitude * jnp.sin(current.oscillation_frequency * t)
    )
    return speed * jnp.stack([jnp.cos(jnp.asarray(current.direction)), jnp.sin(jnp.asarray(current.direction))])


def safe_norm(u):
    """‖u‖ along the last axis with a zero (not NaN) gradient at u = 0."""
    sq = jnp.sum(u * u, axis=-1)
    pos = sq > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


def drag_forces(plant: Plant, phi, dphi, v_w):
    """Morison drag on each link centre, f_i = ½ ρ C_d A_i ‖u_i‖ u_i with u_i = J_i φ̇ − v_w (eq. 3).

    Returns (f, u), each of shape (links, 2): forces in N and relative velocities in m/s.
    """
    mp = mass_properties(plant)
    v = link_jacobians(plant, phi) @ dphi  # (2 links, 2 xy)
    u = v - v_w
    f = (0.5 * plant.rho * plant.cd * mp.area * safe_norm(u))[:, None] * u
    return f, u


def hydrodynamic_disturbance(plant: Plant, phi, dphi, t, v_w=None):
    """f_dis, the generalised drag torque; it enters eq. 4 as −f_dis.

    ``plant.drag_model == "lumped"``: f_dis = Σ_i J_iᵀ f_i (docs/MODEL.md §1 decision for eqs. 2, 3, 33–39);
    ``"strip"``: :func:`strip_drag_torque`. ``v_w``: the current at ``t`` if the caller has it
    (:func:`water_current`, computed here otherwise).
    """
    if v_w is None:
        v_w = water_current(plant.current, t)
    if plant.drag_model == "strip":
        return strip_drag_torque(plant, phi, dphi, v_w)
    if uses_generic_model(plant):
        from jaxuw.model import nlink

        return nlink.hydrodynamic_disturbance(plant, phi, dphi, v_w)
    f, _ = drag_forces(plant, phi, dphi, v_w)
    jac = link_jacobians(plant, phi)
    return jnp.einsum("lxj,lx->j", jac, f)


def strip_drag_torque(plant: Plant, phi, dphi, v_w):
    r"""Strip-theory Morison drag with the cross-flow principle, as a generalised torque (N·m).

    At arc length s ∈ [0, l_i] along link i (unit vector e_i, normal n_i), the point's velocity is
    v(s) = J_i(s) φ̇ with J_1(s) = s n_1 [1, 0] and J_2(s) = l_1 n_1 [1, 0] + s n_2 [1, 1]; the
    relative velocity u = v − v_w has the normal part u_n = (u·n_i) n_i, and the force per unit
    length is f(s) = ½ ρ C_d (2R_i) |u·n_i| (u·n_i) n_i (the tangential part is neglected:
    cross-flow principle). Then

    .. math:: f_{dis} = \sum_i \int_0^{l_i} J_i(s)^T f(s)\, ds

    by ``plant.strip_points``-node Gauss–Legendre quadrature on each link. In still water, for
    one link rotating at ω, this is ½ ρ C_d 2R |ω| ω l⁴/4 about its joint (tested).
    """
    x, w = np.polynomial.legendre.leggauss(plant.strip_points)  # nodes on [-1, 1]
    dt = jnp.asarray(phi).dtype
    x, w = jnp.asarray(x, dt), jnp.asarray(w, dt)
    l = jnp.asarray(plant.length)
    r = jnp.asarray(plant.radius)
    a1, a12 = phi[0], phi[0] + phi[1]
    n1 = jnp.stack([-jnp.sin(a1), jnp.cos(a1)])
    n2 = jnp.stack([-jnp.sin(a12), jnp.cos(a12)])
    k = 0.5 * plant.rho * plant.cd * 2.0 * r  # per unit length, per link
    # link 1: s ∈ [0, l1]; only φ̇1 moves it
    s1 = 0.5 * l[0] * (x + 1.0)
    un1 = s1 * dphi[0] - v_w @ n1  # (K,) normal relative speed u·n_1
    f1 = k[0] * jnp.abs(un1) * un1  # force per length along n_1
    tau1_link1 = 0.5 * l[0] * jnp.sum(w * s1 * f1)  # J_1(s)ᵀ n_1 = (s, 0)
    # link 2: v(s) = l1 φ̇1 n1 + s (φ̇1 + φ̇2) n2
    s2 = 0.5 * l[1] * (x + 1.0)
    un2 = l[0] * dphi[0] * (n1 @ n2) + s2 * (dphi[0] + dphi[1]) - v_w @ n2
    f2 = k[1] * jnp.abs(un2) * un2
    c = n1 @ n2  # cos φ2: J_2(s)ᵀ n_2 = (l1 cos φ2 + s, s)
    tau_link2 = 0.5 * l[1] * jnp.stack([jnp.sum(w * (l[0] * c + s2) * f2), jnp.sum(w * s2 * f2)])
    return tau_link2 + jnp.stack([tau1_link1, jnp.zeros_like(tau1_link1)])


def uses_generic_model(plant: Plant) -> bool:
    """``plant.model``: "closed-form" (2 links, this module), "generic" (:mod:`jaxuw.model.nlink`), or
    "auto" (default): closed form for 2 links, generic otherwise."""
    return plant.model == "generic" or (plant.model == "auto" and plant.n_links != 2)


def solve2(a, b):
    """Explicit solve of the 2×2 system a x = b (Cramer's rule)."""
    det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
    return jnp.stack([a[1, 1] * b[0] - a[0, 1] * b[1], a[0, 0] * b[1] - a[1, 0] * b[0]]) / det


def forward_dynamics(plant: Plant, phi, dphi, tau, f_dis):
    """φ̈ = M(φ)⁻¹ (τ − f_dis − C(φ, φ̇) φ̇ − G(φ)) (eq. 4), explicit 2×2 solve; for the generic
    n-link model (:mod:`jaxuw.model.nlink`) an n×n solve."""
    if uses_generic_model(plant):
        from jaxuw.model import nlink

        return nlink.forward_dynamics(plant, phi, dphi, tau, f_dis)
    rhs = tau - f_dis - coriolis_matrix(plant, phi, dphi) @ dphi - gravity_vector(plant, phi)
    return solve2(inertia_matrix(plant, phi), rhs)

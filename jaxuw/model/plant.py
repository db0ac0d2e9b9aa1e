"""The plant: rigid-body dynamics of the planar underwater arm (docs/MODEL.md §1), the water current and
the hydrodynamic disturbance.

The arm's model is chosen once, by :func:`arm`: the two-link closed form (:mod:`jaxuw.model.two_link`,
eqs. 30, 31) or the n-link Lagrangian model (:mod:`jaxuw.model.nlink`), which define the same
functions. The functions here are that choice's, under the plant's name. All are pure,
single-instance and dtype-preserving; ``vmap`` them at the edge. Shapes for n links: φ, φ̇ ∈ Rⁿ,
matrices n×n. Joint 1 is at the origin, gravity acts along −y.

.. math:: M(φ) \\ddot φ + C(φ, \\dot φ) \\dot φ + G(φ) = τ − f_{dis}      \\qquad (4)
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from jaxuw.config.params import Current, Plant
from jaxuw.model import links, nlink, two_link
from jaxuw.model.links import mass_properties
from jaxuw.model.numerics import sincos


def uses_generic_model(plant: Plant) -> bool:
    """``plant.model``: "closed-form" (2 links, :mod:`jaxuw.model.two_link`), "generic"
    (:mod:`jaxuw.model.nlink`), or "auto" (default): closed form for 2 links, generic otherwise."""
    return plant.model == "generic" or (plant.model == "auto" and plant.n_links != 2)


def arm(plant: Plant):
    """The arm model of ``plant``: the module :mod:`jaxuw.model.two_link` or :mod:`jaxuw.model.nlink`
    (same functions: ``inertia_matrix``, ``coriolis_matrix``, ``gravity_vector``, ``potential_energy``,
    ``centre_jacobians``, ``lumped_drag``, ``forward_dynamics``)."""
    return nlink if uses_generic_model(plant) else two_link


def inertia_matrix(plant: Plant, phi):
    """M(φ), eq. 30 (:func:`jaxuw.model.two_link.inertia_entries`; n links: from the kinetic energy)."""
    return arm(plant).inertia_matrix(plant, phi)


def coriolis_matrix(plant: Plant, phi, dphi):
    """C(φ, φ̇), eq. 31 (:func:`jaxuw.model.two_link.coriolis_entries`; n links: Christoffel symbols)."""
    return arm(plant).coriolis_matrix(plant, phi, dphi)


def gravity_vector(plant: Plant, phi):
    """G(φ), gravity minus buoyancy (:func:`jaxuw.model.two_link.gravity_entries`; n links: ∂U/∂φ)."""
    return arm(plant).gravity_vector(plant, phi)


def potential_energy(plant: Plant, phi):
    """U(φ) with G = ∂U/∂φ."""
    return arm(plant).potential_energy(plant, phi)


def kinetic_energy(plant: Plant, phi, dphi):
    """T = ½ φ̇ᵀ M(φ) φ̇."""
    return 0.5 * dphi @ inertia_matrix(plant, phi) @ dphi


def link_jacobians(plant: Plant, phi):
    """Jacobians of the link-centre velocities, v_r,i = J_i φ̇, shape (n links, 2, n joints)
    (:func:`jaxuw.model.two_link.jacobian_entries`)."""
    return arm(plant).centre_jacobians(plant, phi)


def forward_dynamics(plant: Plant, phi, dphi, tau, f_dis):
    """φ̈ = M(φ)⁻¹ (τ − f_dis − C(φ, φ̇) φ̇ − G(φ)) (eq. 4)."""
    return arm(plant).forward_dynamics(plant, phi, dphi, tau, f_dis)


class InWater(NamedTuple):
    """The arm in the current at one instant: φ̈ (eq. 4), f_dis (eqs. 2, 3) and v_w (Fig. 5)."""

    ddphi: jnp.ndarray  # (n,) rad/s²
    f_dis: jnp.ndarray  # (n,) N·m
    v_w: jnp.ndarray  # (2,) m/s


def arm_in_water(plant: Plant, t, phi, dphi, tau) -> InWater:
    """The plant's derivative at t under the torque τ: v_w(t), f_dis(φ, φ̇, v_w) and
    φ̈ = M⁻¹(τ − f_dis − C φ̇ − G) (eq. 4); what every loop integrates."""
    v_w = water_current(plant.current, t)
    f_dis = hydrodynamic_disturbance(plant, phi, dphi, t, v_w)
    return InWater(forward_dynamics(plant, phi, dphi, tau, f_dis), f_dis, v_w)


def water_current(current: Current, t):
    """v_w(t) ∈ R² (paper Fig. 5): b + s/(1 + exp(k(t_s − t))) + a sin(ωt) along ``direction``."""
    speed = (
        current.base
        + current.step / (1.0 + jnp.exp(current.steepness * (current.step_time - t)))
        + current.oscillation_amplitude * sincos(current.oscillation_frequency * t)[0]
    )
    s, c = sincos(jnp.asarray(current.direction))
    return speed * jnp.stack([c, s])


def drag_forces(plant: Plant, phi, dphi, v_w):
    """Morison drag on each link centre, f_i = ½ ρ C_d A_i ‖u_i‖ u_i with u_i = J_i φ̇ − v_w (eq. 3).

    Returns (f, u), each of shape (links, 2): forces in N and relative velocities in m/s."""
    return links.drag_forces(mass_properties(plant).drag, link_jacobians(plant, phi), dphi, v_w)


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
    return arm(plant).lumped_drag(plant, phi, dphi, v_w)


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
    (s_1, c_1), (s_12, c_12) = sincos(a1), sincos(a12)
    n1 = jnp.stack([-s_1, c_1])
    n2 = jnp.stack([-s_12, c_12])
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

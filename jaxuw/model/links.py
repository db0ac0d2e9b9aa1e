"""The links of the arm: derived mass properties (eqs. 1, 29, 30) and the Morison drag force on a link
(eq. 3), shared by the two-link closed form (:mod:`jaxuw.model.two_link`) and the n-link model
(:mod:`jaxuw.model.nlink`)."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from jaxuw.config.params import Plant
from jaxuw.model.numerics import norm2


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
    drag: jnp.ndarray  # lumped drag coefficient k_d = ½ ρ C_d A, kg/m (eq. 3)


def mass_properties(plant: Plant) -> MassProperties:
    """V_i = π R_i² l_i, m_a,i = C_a ρ V_i (eq. 29), b_i = ρ V_i (eq. 1), A_i = 2 R_i l_i (or π R_i²),
    w_i = m_r,i − net_weight · b_i, I_c,i = inertia_factor · m_i l_i² (eq. 30: ¼), k_d,i = ½ ρ C_d A_i.

    The one place the derived link quantities are computed."""
    l = jnp.asarray(plant.length)
    r = jnp.asarray(plant.radius)
    vol = jnp.pi * r**2 * l
    b = plant.rho * vol
    m_dry = jnp.asarray(plant.m_dry)
    m = m_dry + plant.ca * b
    area = jnp.pi * r**2 if plant.drag_area == "disc" else 2.0 * r * l
    return MassProperties(
        m=m,
        b=b,
        l=l,
        lc=0.5 * l,
        area=area,
        m_dry=m_dry,
        weight=m_dry - plant.net_weight * b,
        inertia=plant.inertia_factor * m * l**2,
        drag=0.5 * plant.rho * plant.cd * area,
    )


def morison_force(kd, ux, uy):
    """The lumped Morison drag on a link centre, f = k_d ‖u‖ u (eq. 3), u = v_r − v_w the centre's
    velocity relative to the water; components (ux, uy) → (fx, fy), element-wise over links."""
    n = norm2(ux, uy)
    return kd * n * ux, kd * n * uy


def drag_forces(kd, jac, dphi, v_w):
    """f_i and u_i, each of shape (links, 2), for centre Jacobians ``jac`` (links, 2, n): u_i = J_i φ̇ − v_w,
    f_i = :func:`morison_force` (eq. 3)."""
    u = jac @ dphi - v_w
    fx, fy = morison_force(kd, u[:, 0], u[:, 1])
    return jnp.stack([fx, fy], axis=-1), u

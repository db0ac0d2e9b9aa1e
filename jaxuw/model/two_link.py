r"""The closed form of the planar two-link arm in water (docs/MODEL.md §1, eqs. 4, 30, 31).

Each term is written once, in *scalar form*: per joint, from the link angles' sines and cosines
(:class:`Trig`) and the constants of :func:`constants`. The fused step of :mod:`jaxuw.sim.kernel`
composes these functions directly (under ``vmap`` every intermediate is then a ``(P,)`` array that
XLA fuses, instead of tiny 2×2 ``dot`` and ``stack`` kernels); the matrix forms below
(:func:`inertia_matrix`, :func:`coriolis_matrix`, …) stack the same entries for the generic path,
the invariant tests and the Pinocchio comparison. :mod:`jaxuw.model.nlink` defines the same
matrix-form functions for n links; :func:`jaxuw.model.plant.arm` picks one of the two.

.. math:: M(φ) \ddot φ + C(φ, \dot φ) \dot φ + G(φ) = τ − f_{dis}      \qquad (4)
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from jaxuw.config.params import Plant
from jaxuw.model.links import mass_properties, morison_force
from jaxuw.model.numerics import sincos


class Trig(NamedTuple):
    """sin and cos of φ1, φ2 and φ1 + φ2."""

    s1: jnp.ndarray
    c1: jnp.ndarray
    s2: jnp.ndarray
    c2: jnp.ndarray
    s12: jnp.ndarray
    c12: jnp.ndarray


class Constants(NamedTuple):
    """What the closed form needs of the plant, computed once per rollout (:func:`constants`)."""

    l1: jnp.ndarray  # link 1 length, m
    lc1: jnp.ndarray  # centre-of-mass distances, m
    lc2: jnp.ndarray
    m11c: jnp.ndarray  # the constant part of M11: m1 lc1² + I_c1 + m2 l1² + M22, kg m²
    m22: jnp.ndarray  # M22 = m2 lc2² + I_c2, kg m²
    hc: jnp.ndarray  # m2 l1 lc2 (h = hc sin φ2 in eq. 31), kg m²
    w1: jnp.ndarray  # link weights g·w_i, N
    w2: jnp.ndarray
    kd1: jnp.ndarray  # ½ ρ C_d A_i, kg/m (eq. 3)
    kd2: jnp.ndarray


def constants(plant: Plant) -> Constants:
    """The closed form's constants from :func:`jaxuw.model.links.mass_properties`."""
    mp = mass_properties(plant)
    m2, l1, lc1, lc2 = mp.m[1], mp.l[0], mp.lc[0], mp.lc[1]
    m22 = m2 * lc2**2 + mp.inertia[1]
    return Constants(
        l1=l1,
        lc1=lc1,
        lc2=lc2,
        m11c=mp.m[0] * lc1**2 + mp.inertia[0] + m2 * l1**2 + m22,
        m22=m22,
        hc=m2 * l1 * lc2,
        w1=plant.g * mp.weight[0],
        w2=plant.g * mp.weight[1],
        kd1=mp.drag[0],
        kd2=mp.drag[1],
    )


def trig(phi1, phi2) -> Trig:
    """The link angles' sines and cosines, by :func:`jaxuw.model.numerics.sincos`."""
    s1, c1 = sincos(phi1)
    s2, c2 = sincos(phi2)
    s12, c12 = sincos(phi1 + phi2)
    return Trig(s1, c1, s2, c2, s12, c12)


def inertia_entries(k: Constants, tr: Trig):
    """(M11, M12, M22) of eq. 30, link inertia I_c,i = κ m_i l_i² about the centre of mass:

    M11 = m1 lc1² + m2(l1² + lc2² + 2 l1 lc2 cos φ2) + I_c1 + I_c2,
    M12 = M21 = m2(lc2² + l1 lc2 cos φ2) + I_c2,   M22 = m2 lc2² + I_c2."""
    return k.m11c + 2.0 * k.hc * tr.c2, k.m22 + k.hc * tr.c2, k.m22


def coriolis_entries(k: Constants, tr: Trig, d1, d2):
    """(C11, C12, C21) of eq. 31 (C22 = 0), h = m2 l1 lc2 sin φ2: C = [[−h φ̇2, −h(φ̇1+φ̇2)], [h φ̇1, 0]]."""
    h = k.hc * tr.s2
    return -h * d2, -h * (d1 + d2), h * d1


def gravity_entries(k: Constants, tr: Trig):
    """(G1, G2), gravity minus buoyancy [docs/MODEL.md §1 decision]:

    G1 = g[w1 lc1 + w2 l1] cos φ1 + g w2 lc2 cos(φ1 + φ2),   G2 = g w2 lc2 cos(φ1 + φ2),

    w_i = m_r,i (the dry mass: buoyancy cancels the added mass, so C_a changes only M) or, with
    ``net_weight = 1``, the net weight m_r,i − ρV_i (:func:`jaxuw.model.links.mass_properties`)."""
    g2 = k.w2 * k.lc2 * tr.c12
    return (k.w1 * k.lc1 + k.w2 * k.l1) * tr.c1 + g2, g2


def jacobian_entries(k: Constants, tr: Trig):
    """Link-centre velocity Jacobians, v_r,i = J_i φ̇ (docs/MODEL.md §1, corrected signs):
    J1 = [[−lc1 s1, 0], [lc1 c1, 0]], J2 = [[−l1 s1 − lc2 s12, −lc2 s12], [l1 c1 + lc2 c12, lc2 c12]].
    Returns ((J1 first column), (J2 rows)) = ((j1x, j1y), (j2x1, j2x2, j2y1, j2y2))."""
    return (
        (-k.lc1 * tr.s1, k.lc1 * tr.c1),
        (-k.l1 * tr.s1 - k.lc2 * tr.s12, -k.lc2 * tr.s12, k.l1 * tr.c1 + k.lc2 * tr.c12, k.lc2 * tr.c12),
    )


def lumped_drag_entries(k: Constants, tr: Trig, d1, d2, vwx, vwy):
    """f_dis = Σ_i J_iᵀ f_i with the Morison force f_i at each link centre (eqs. 2, 3): (f_dis,1, f_dis,2)."""
    (j1x, j1y), (j2x1, j2x2, j2y1, j2y2) = jacobian_entries(k, tr)
    f1x, f1y = morison_force(k.kd1, j1x * d1 - vwx, j1y * d1 - vwy)
    f2x, f2y = morison_force(k.kd2, j2x1 * d1 + j2x2 * d2 - vwx, j2y1 * d1 + j2y2 * d2 - vwy)
    return j1x * f1x + j1y * f1y + j2x1 * f2x + j2y1 * f2y, j2x2 * f2x + j2y2 * f2y


def acceleration_entries(k: Constants, tr: Trig, d1, d2, u1, u2):
    """φ̈ = M⁻¹ (u − C φ̇ − G) (eq. 4) for the net applied torque u = τ − f_dis, by Cramer's rule."""
    c11, c12, c21 = coriolis_entries(k, tr, d1, d2)
    g1, g2 = gravity_entries(k, tr)
    M11, M12, M22 = inertia_entries(k, tr)
    b1 = u1 - (c11 * d1 + c12 * d2) - g1
    b2 = u2 - c21 * d1 - g2
    det = M11 * M22 - M12 * M12
    return (M22 * b1 - M12 * b2) / det, (M11 * b2 - M12 * b1) / det


def potential_entries(k: Constants, tr: Trig):
    """U(φ) with G = ∂U/∂φ: heights of the centres of mass weighted by the weights g·w_i."""
    return k.w1 * k.lc1 * tr.s1 + k.w2 * (k.l1 * tr.s1 + k.lc2 * tr.s12)


# --------------------------------------------------------------------------------- matrix forms
def _at(plant: Plant, phi):
    return constants(plant), trig(phi[0], phi[1])


def inertia_matrix(plant: Plant, phi):
    """M(φ), eq. 30 (:func:`inertia_entries`), shape (2, 2)."""
    m11, m12, m22 = inertia_entries(*_at(plant, phi))
    return jnp.stack([jnp.stack([m11, m12]), jnp.stack([m12, m22])])


def coriolis_matrix(plant: Plant, phi, dphi):
    """C(φ, φ̇), eq. 31 (:func:`coriolis_entries`), shape (2, 2)."""
    c11, c12, c21 = coriolis_entries(*_at(plant, phi), dphi[0], dphi[1])
    return jnp.stack([jnp.stack([c11, c12]), jnp.stack([c21, jnp.zeros_like(c21)])])


def gravity_vector(plant: Plant, phi):
    """G(φ) (:func:`gravity_entries`), shape (2,)."""
    return jnp.stack(gravity_entries(*_at(plant, phi)))


def potential_energy(plant: Plant, phi):
    """U(φ) (:func:`potential_entries`)."""
    return potential_entries(*_at(plant, phi))


def centre_jacobians(plant: Plant, phi):
    """J_i of :func:`jacobian_entries`, shape (2 links, 2 xy, 2 joints)."""
    (j1x, j1y), (j2x1, j2x2, j2y1, j2y2) = jacobian_entries(*_at(plant, phi))
    z = jnp.zeros_like(j1x)
    return jnp.stack(
        [
            jnp.stack([jnp.stack([j1x, z]), jnp.stack([j1y, z])]),
            jnp.stack([jnp.stack([j2x1, j2x2]), jnp.stack([j2y1, j2y2])]),
        ]
    )


def lumped_drag(plant: Plant, phi, dphi, v_w):
    """f_dis of the lumped Morison drag (:func:`lumped_drag_entries`), shape (2,)."""
    return jnp.stack(lumped_drag_entries(*_at(plant, phi), dphi[0], dphi[1], v_w[0], v_w[1]))


def forward_dynamics(plant: Plant, phi, dphi, tau, f_dis):
    """φ̈ of eq. 4 (:func:`acceleration_entries`), shape (2,)."""
    u = tau - f_dis
    return jnp.stack(acceleration_entries(*_at(plant, phi), dphi[0], dphi[1], u[0], u[1]))

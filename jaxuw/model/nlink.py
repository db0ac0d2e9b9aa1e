r"""The generic n-link planar underwater arm: M from the kinetic energy, C from its Christoffel symbols.

For n ≥ 2 links modelled like the paper's two (solid cylinders of radius R_i and length l_i, centre
of mass at l_i/2, added mass C_a ρ V_i, buoyancy ρ V_i, lumped Morison drag at each centre):

* absolute link angles a_i = φ_1 + … + φ_i, link directions e_i = (cos a_i, sin a_i);
* centre positions p_i = Σ_{k<i} l_k e_k + lc_i e_i, their Jacobians J_i = ∂p_i/∂φ (``jax.jacfwd``);
* kinetic energy T = ½ Σ_i m_i |J_i φ̇|² + ½ Σ_i I_i (φ̇_1 + … + φ̇_i)², I_i = ¼ m_i l_i²
  (the link inertia of eq. 30 as printed), so M(φ) = ∂²T/∂φ̇² (``jax.hessian``);
* C_ij = Σ_k c_ijk φ̇_k with the Christoffel symbols
  c_ijk = ½ (∂M_ij/∂φ_k + ∂M_ik/∂φ_j − ∂M_jk/∂φ_i)  (``jax.jacfwd`` of M), so Ṁ − 2C is skew;
* G = ∂U/∂φ (``jax.grad``) with U = g Σ_i (m_i − b_i) y_i = g Σ_i m_r,i y_i (docs/MODEL.md §1: buoyancy
  cancels the added mass; as in :func:`jaxuw.model.plant.gravity_vector`);
* f_dis = Σ_i J_iᵀ f_i with the lumped Morison force of :func:`jaxuw.model.links.morison_force`.

The functions have the names and signatures of :mod:`jaxuw.model.two_link`'s matrix forms, so that
:func:`jaxuw.model.plant.arm` can pick either. For n = 2 this equals the closed form (tested), which
stays the fast default; ``plant.model = "generic"`` forces this path for two links too.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxuw.config.params import Plant
from jaxuw.model.links import drag_forces, mass_properties


def centre_positions(plant: Plant, phi):
    """p_i, shape (n, 2): joint 1 at the origin, link i's centre at Σ_{k<i} l_k e_k + (l_i/2) e_i."""
    l = mass_properties(plant).l
    a = jnp.cumsum(phi)
    # XLA's sin and cos, not the polynomial sincos: the mass matrix and C differentiate these
    # positions twice, and the polynomial's derivatives make a 3-link tune about 35 % slower
    e = jnp.stack([jnp.cos(a), jnp.sin(a)], axis=-1)  # (n, 2)
    joints = jnp.cumsum(l[:, None] * e, axis=0) - l[:, None] * e  # Σ_{k<i} l_k e_k
    return joints + 0.5 * l[:, None] * e


def centre_jacobians(plant: Plant, phi):
    """J_i = ∂p_i/∂φ, shape (n links, 2 xy, n joints)."""
    return jax.jacfwd(centre_positions, argnums=1)(plant, phi)


def kinetic_energy(plant: Plant, phi, dphi):
    """T = ½ Σ_i (m_i ‖v_i‖² + I_c,i ω_i²), ω_i = φ̇_1 + … + φ̇_i, I_c,i = inertia_factor · m_i l_i²."""
    mp = mass_properties(plant)
    v = centre_jacobians(plant, phi) @ dphi  # (n, 2)
    omega = jnp.cumsum(dphi)
    return 0.5 * jnp.sum(mp.m * jnp.sum(v * v, axis=-1)) + 0.5 * jnp.sum(mp.inertia * omega**2)


def inertia_matrix(plant: Plant, phi):
    """M(φ) = ∂²T/∂φ̇² (T is quadratic in φ̇, so this is exact at φ̇ = 0)."""
    return jax.hessian(kinetic_energy, argnums=2)(plant, phi, jnp.zeros_like(phi))


def coriolis_matrix(plant: Plant, phi, dphi):
    """C(φ, φ̇) from the Christoffel symbols of M (the choice that makes Ṁ − 2C skew-symmetric)."""
    dM = jax.jacfwd(inertia_matrix, argnums=1)(plant, phi)  # dM[i, j, k] = ∂M_ij/∂φ_k
    c = 0.5 * (dM + jnp.swapaxes(dM, 1, 2) - jnp.transpose(dM, (2, 0, 1)))  # [i,j,k]: ∂M_jk/∂φ_i last
    return jnp.einsum("ijk,k->ij", c, dphi)


def potential_energy(plant: Plant, phi):
    """U = g Σ_i w_i y_i, w_i = m_r,i − net_weight · ρV_i (gravity minus buoyancy at each centre)."""
    return plant.g * jnp.sum(mass_properties(plant).weight * centre_positions(plant, phi)[:, 1])


def gravity_vector(plant: Plant, phi):
    return jax.grad(potential_energy, argnums=1)(plant, phi)


def lumped_drag(plant: Plant, phi, dphi, v_w):
    """f_dis = Σ_i J_iᵀ f_i, f_i = ½ ρ C_d A_i |u_i| u_i, u_i = J_i φ̇ − v_w (lumped drag, eqs. 2, 3)."""
    jac = centre_jacobians(plant, phi)
    f, _ = drag_forces(mass_properties(plant).drag, jac, dphi, v_w)
    return jnp.einsum("lxj,lx->j", jac, f)


def forward_dynamics(plant: Plant, phi, dphi, tau, f_dis):
    """φ̈ = M⁻¹ (τ − f_dis − C φ̇ − G) (eq. 4), by an n×n linear solve."""
    rhs = tau - f_dis - coriolis_matrix(plant, phi, dphi) @ dphi - gravity_vector(plant, phi)
    return jnp.linalg.solve(inertia_matrix(plant, phi), rhs)

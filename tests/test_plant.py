"""Invariants of the plant (docs/MODEL.md §1): M SPD, Ṁ − 2C skew, energy, drag power."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxuw.config.params import Current, Plant
from jaxuw.model import plant as P
from jaxuw.sim.integrators import rk4_step
from jaxuw.sim.simulate import as_arrays

PLANT = as_arrays(Plant(), jnp.float64)


def states(rng, n=200):
    return rng.uniform(-4, 4, (n, 2)), rng.uniform(-3, 3, (n, 2))


def test_inertia_symmetric_positive_definite(rng):
    inertia = jax.jit(lambda q: P.inertia_matrix(PLANT, q))  # one program for every state
    for phi, _ in zip(*states(rng)):
        M = np.asarray(inertia(jnp.asarray(phi)))
        assert np.allclose(M, M.T, rtol=0, atol=0)
        assert np.all(np.linalg.eigvalsh(M) > 0)


def test_mdot_minus_2c_is_skew_symmetric(rng):
    @jax.jit
    def skew(phi, dphi):  # Ṁ = dM/dφ · φ̇ by forward-mode differentiation
        _, Mdot = jax.jvp(lambda q: P.inertia_matrix(PLANT, q), (phi,), (dphi,))
        return Mdot - 2 * P.coriolis_matrix(PLANT, phi, dphi)

    for phi, dphi in zip(*states(rng)):
        S = np.asarray(skew(jnp.asarray(phi), jnp.asarray(dphi)))
        assert np.allclose(S, -S.T, atol=1e-13)
        assert np.abs(np.diag(S)).max() < 1e-13


def test_gravity_is_gradient_of_potential(rng):
    both = jax.jit(
        lambda q: (jax.grad(lambda r: P.potential_energy(PLANT, r))(q), P.gravity_vector(PLANT, q))
    )
    for phi, _ in zip(*states(rng, 50)):
        np.testing.assert_allclose(*both(jnp.asarray(phi)), atol=1e-12)


def test_gravity_of_the_horizontal_arm_dry_and_net_weight():
    """At φ = 0 (arm along +x) G is the weights' moments about the joints, written out by hand from
    Table 1: the dry weight (default; the added mass does not enter G, whatever C_a) or the net weight."""
    g, l1, lc1, lc2 = 9.81, 0.35, 0.175, 0.155
    V = np.pi * 0.1**2 * np.array([0.35, 0.31])
    zero = jnp.zeros(2)
    for w, plant in [
        (np.array([2.0, 0.85]), PLANT),
        (np.array([2.0, 0.85]), dataclasses.replace(PLANT, ca=jnp.asarray(0.3))),
        (np.array([2.0, 0.85]) - 1000.0 * V, dataclasses.replace(PLANT, net_weight=jnp.asarray(1.0))),
    ]:
        G2 = g * w[1] * lc2
        np.testing.assert_allclose(
            P.gravity_vector(plant, zero), [g * (w[0] * lc1 + w[1] * l1) + G2, G2], rtol=1e-14
        )


def _free_motion(plant, phi, dphi, dt, steps):
    zero = jnp.zeros(2)

    def f(t, x):
        q, v = x
        return (v, P.forward_dynamics(plant, q, v, zero, zero)), None

    def body(x, _):
        return rk4_step(f, 0.0, x, dt)[0], None

    return jax.lax.scan(body, (phi, dphi), None, length=steps)[0]


@pytest.mark.parametrize("gravity", [False, True])
def test_energy_conserved_without_drag_and_torque(gravity):
    plant = dataclasses.replace(PLANT, g=jnp.asarray(9.81 if gravity else 0.0))
    phi, dphi = jnp.array([0.3, -1.2]), jnp.array([1.5, -2.0])

    def energy(q, v):
        return P.kinetic_energy(plant, q, v) + P.potential_energy(plant, q)

    e0 = energy(phi, dphi)
    q, v = jax.jit(_free_motion, static_argnums=(3, 4))(plant, phi, dphi, 1e-3, 3000)
    assert abs(float(energy(q, v) - e0)) < 1e-9 * abs(float(e0))


def test_drag_opposes_relative_motion(rng):
    plant = dataclasses.replace(PLANT)
    drag = jax.jit(lambda q, v, t: P.drag_forces(plant, q, v, P.water_current(plant.current, t)))
    for phi, dphi in zip(*states(rng)):
        for t in (0.0, 34.0, 60.0):
            f, u = drag(jnp.asarray(phi), jnp.asarray(dphi), t)
            # Morison: each link's force is ½ρC_dA‖u‖ times u, against the relative motion
            k = 0.5 * 1000.0 * 0.82 * 2 * 0.1 * np.array([0.35, 0.31])
            np.testing.assert_allclose(f, (k * np.linalg.norm(u, axis=1))[:, None] * u, rtol=1e-13)
    # in still water, the disturbance torque dissipates the arm's own motion: −f_disᵀ φ̇ ≤ 0
    still = dataclasses.replace(PLANT, current=as_arrays(Current(base=0.0, step=0.0), jnp.float64))
    disturbance = jax.jit(lambda q, v: P.hydrodynamic_disturbance(still, q, v, 10.0))
    for phi, dphi in zip(*states(rng)):
        fd = disturbance(jnp.asarray(phi), jnp.asarray(dphi))
        assert float(-fd @ dphi) <= 1e-15


def test_water_current_profile():
    cur = as_arrays(Current(), jnp.float64)
    np.testing.assert_allclose(P.water_current(cur, 0.0), [0.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(P.water_current(cur, 34.0), [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(P.water_current(cur, 60.0), [1.5, 0.0], atol=1e-12)


def test_explicit_solve_matches_linalg(rng):
    """Eq. 4's explicit 2×2 solve (:func:`jaxuw.model.two_link.acceleration_entries`) equals
    M⁻¹ (τ − f_dis − C φ̇ − G) by LAPACK."""
    for phi, dphi in zip(*states(rng, 20)):
        phi, dphi = jnp.asarray(phi), jnp.asarray(dphi)
        tau, f = jnp.asarray(rng.normal(size=2)), jnp.asarray(rng.normal(size=2))
        rhs = tau - f - P.coriolis_matrix(PLANT, phi, dphi) @ dphi - P.gravity_vector(PLANT, phi)
        np.testing.assert_allclose(
            P.forward_dynamics(PLANT, phi, dphi, tau, f),
            jnp.linalg.solve(P.inertia_matrix(PLANT, phi), rhs),
            rtol=1e-11,
            atol=1e-12,
        )

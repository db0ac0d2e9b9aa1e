"""The generic n-link model (jaxuw.model.nlink): equal to the closed form for n = 2, invariants for n = 3, 4."""

import dataclasses
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxuw
from jaxuw.config import ConfigError, from_dict
from jaxuw.config.params import Plant
from jaxuw.config.text import load_toml
from jaxuw.model import nlink
from jaxuw.model import plant as P
from jaxuw.sim.simulate import as_arrays
from tests.conftest import ROOT


def plant_n(n, **kw):
    rng = np.random.default_rng(n)
    p = Plant(
        m_dry=tuple(rng.uniform(0.5, 2.0, n)),
        length=tuple(rng.uniform(0.2, 0.4, n)),
        radius=tuple(rng.uniform(0.05, 0.1, n)),
        model="generic",
        **kw,
    )
    return as_arrays(p, jnp.float64)


@pytest.mark.slow
def test_generic_model_equals_closed_form_for_two_links(rng):
    closed = as_arrays(Plant(), jnp.float64)
    generic = dataclasses.replace(closed, model="generic")

    @jax.jit
    def terms(plant, phi, dphi, tau):  # M, C φ̇, G, f_dis at t = 0 and 40 s, φ̈: one program per model
        f = P.hydrodynamic_disturbance(closed, phi, dphi, 40.0)
        return (
            P.inertia_matrix(plant, phi),
            P.coriolis_matrix(plant, phi, dphi) @ dphi,
            P.gravity_vector(plant, phi),
            [P.hydrodynamic_disturbance(plant, phi, dphi, t) for t in (0.0, 40.0)],
            P.forward_dynamics(plant, phi, dphi, tau, f),
        )

    for _ in range(4):
        phi, dphi = jnp.asarray(rng.uniform(-3, 3, 2)), jnp.asarray(rng.uniform(-2, 2, 2))
        tau = jnp.asarray(rng.normal(size=2))
        g, c = terms(generic, phi, dphi, tau), terms(closed, phi, dphi, tau)
        np.testing.assert_allclose(g[0], c[0], rtol=1e-13)
        np.testing.assert_allclose(g[1], c[1], atol=1e-12)
        np.testing.assert_allclose(g[2], c[2], atol=1e-12)
        for a, b in zip(g[3], c[3]):
            np.testing.assert_allclose(a, b, atol=1e-12)
        np.testing.assert_allclose(g[4], c[4], rtol=1e-10, atol=1e-10)


@pytest.mark.slow  # two rollouts
def test_generic_rollout_equals_closed_form_rollout():
    base = {"task": {"duration": 1.0, "eval_window": 0.5}, "sim": {"dt": 5e-4, "policy": "uniform"}}
    a = jaxuw.simulate(jaxuw.PAPER_GA, config=from_dict(base))
    b = jaxuw.simulate(jaxuw.PAPER_GA, config=from_dict({**base, "plant": {"model": "generic"}}))
    np.testing.assert_allclose(b.fitness, a.fitness, rtol=1e-8)


@pytest.mark.slow
@pytest.mark.parametrize("n", [3, 4])
def test_mass_matrix_spd_and_mdot_minus_2c_skew(n, rng):
    plant = plant_n(n)

    @jax.jit
    def m_and_skew(phi, dphi):  # M and Ṁ − 2C, Ṁ = dM/dφ · φ̇ by forward-mode differentiation
        M, Mdot = jax.jvp(lambda q: nlink.inertia_matrix(plant, q), (phi,), (dphi,))
        return M, Mdot - 2 * nlink.coriolis_matrix(plant, phi, dphi)

    for _ in range(2):
        phi, dphi = jnp.asarray(rng.uniform(-3, 3, n)), jnp.asarray(rng.uniform(-2, 2, n))
        M, S = m_and_skew(phi, dphi)
        np.testing.assert_allclose(M, M.T, atol=1e-14)
        assert np.linalg.eigvalsh(np.asarray(M)).min() > 0
        np.testing.assert_allclose(S, -S.T, atol=1e-12)


def _numpy_mass_matrix(m, l, phi):
    """Independent NumPy M(φ) = Σ m_i J_iᵀ J_i + I_i j_ωᵀ j_ω with hand-written centre Jacobians."""
    n = len(m)
    a = np.cumsum(phi)
    M = np.zeros((n, n))
    for i in range(n):
        J = np.zeros((2, n))
        for k in range(n):  # ∂p_i/∂φ_k: the links from k to i turn
            if k > i:
                continue
            for j in range(k, i + 1):
                r = l[j] if j < i else 0.5 * l[j]
                J[:, k] += r * np.array([-np.sin(a[j]), np.cos(a[j])])
        jw = np.array([1.0 if k <= i else 0.0 for k in range(n)])
        M += m[i] * J.T @ J + 0.25 * m[i] * l[i] ** 2 * np.outer(jw, jw)
    return M


def test_three_link_mass_matrix_matches_numpy(rng):
    plant = plant_n(3)
    m = np.asarray(plant.m_dry) + np.pi * np.asarray(plant.radius) ** 2 * np.asarray(plant.length) * 1000.0
    for _ in range(5):
        phi = rng.uniform(-3, 3, 3)
        np.testing.assert_allclose(
            nlink.inertia_matrix(plant, jnp.asarray(phi)),
            _numpy_mass_matrix(m, np.asarray(plant.length), phi),
            rtol=1e-12,
        )


def test_three_link_energy_conserved_without_drag_and_torque():
    plant = dataclasses.replace(plant_n(3), cd=jnp.asarray(0.0))
    phi0, dphi0 = jnp.array([0.3, -0.8, 0.5]), jnp.array([1.0, -1.5, 2.0])

    def energy(q, v):
        return nlink.kinetic_energy(plant, q, v) + nlink.potential_energy(plant, q)

    def f(x):
        q, v = x
        acc = nlink.forward_dynamics(plant, q, v, jnp.zeros(3), jnp.zeros(3))
        return (v, acc)

    def step(x, _):
        h = 1e-3
        k1 = f(x)
        k2 = f(jax.tree.map(lambda a, b: a + 0.5 * h * b, x, k1))
        k3 = f(jax.tree.map(lambda a, b: a + 0.5 * h * b, x, k2))
        k4 = f(jax.tree.map(lambda a, b: a + h * b, x, k3))
        return jax.tree.map(
            lambda a, b1, b2, b3, b4: a + h / 6 * (b1 + 2 * b2 + 2 * b3 + b4), x, k1, k2, k3, k4
        ), None

    x, _ = jax.jit(lambda x: jax.lax.scan(step, x, None, length=2000))((phi0, dphi0))
    e0, e1 = energy(phi0, dphi0), energy(*x)
    assert abs(float(e1 - e0)) < 1e-8 * abs(float(e0))


@pytest.mark.slow
def test_three_link_config_simulates_and_tunes_end_to_end():
    cfg = from_dict(load_toml(os.path.join(ROOT, "examples", "three_link.toml")))
    assert len(cfg.plant.m_dry) == 3 and len(cfg.gains.gamma) == 3
    small = from_dict(
        {
            "task": {"duration": 0.5, "eval_window": 0.25},
            "sim": {"dt": 5e-4, "policy": "uniform"},
            "ga": {"population": 4, "generations": 2},
        },
        base=cfg,
    )
    res = jaxuw.tune(small)
    assert res.populations.shape == (2, 4, 8 * 9)  # 8 genes: one γ per link
    assert len(res.best_gains.gamma) == 3 and np.isfinite(res.best_fitness)
    sim = jaxuw.simulate(res.best_gains, config=small)
    assert len(sim.metrics["max_abs_e1_window"]) == 3
    np.testing.assert_allclose(sim.fitness, res.best_fitness, rtol=1e-6)


def test_n_link_validation_errors():
    three = {
        "plant": {"m_dry": [1.0, 1.0, 1.0], "length": [0.3] * 3, "radius": [0.1] * 3},
        "task": {
            "amplitude": [1.0] * 3,
            "frequency": [0.5] * 3,
            "phase": [0.0] * 3,
            "offset": [0.0] * 3,
            "dphi0": [0.0] * 3,
        },
    }
    with pytest.raises(ConfigError, match="gamma1..gamma3"):
        from_dict(three)
    ok = {**three, "gains": {"gamma3": 0.1}}
    from_dict(ok)
    with pytest.raises(ConfigError, match="plant.model"):
        from_dict({**ok, "plant": {**three["plant"], "model": "closed-form"}})
    with pytest.raises(ConfigError, match="plant.drag_model"):
        from_dict({**ok, "plant": {**three["plant"], "drag_model": "strip"}})
    with pytest.raises(ConfigError, match="gains.gamma3"):
        from_dict({"gains": {"gamma4": 0.1}})
    with pytest.raises(ConfigError, match="plant.m_dry"):
        from_dict({"plant": {"m_dry": [1.0]}})

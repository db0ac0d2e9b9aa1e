"""Strip-theory drag (plant.drag_model = "strip"): closed form, quadrature convergence, a NumPy twin."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad

import jaxuw
from jaxuw.config import ConfigError, from_dict
from jaxuw.config.params import Current, Plant
from jaxuw.model import plant as P
from jaxuw.model.links import mass_properties
from jaxuw.sim.simulate import as_arrays


def strip_plant(points=8, **current):
    return as_arrays(Plant(drag_model="strip", strip_points=points, current=Current(**current)), jnp.float64)


STILL = dict(base=0.0, step=0.0)


@pytest.mark.parametrize("omega", [1.3, -0.7])
def test_single_link_rotating_in_still_water_has_the_closed_form(omega):
    """Joint 2 alone turning at ω (link 1 at rest): per unit length k s² |ω|ω on link 2, so
    τ2 = k|ω|ω l2⁴/4 and τ1 = k|ω|ω (l1 cos φ2 l2³/3 + l2⁴/4), k = ½ ρ C_d 2R."""
    plant = strip_plant(4, **STILL)
    phi = jnp.array([0.4, 0.7])
    tau = P.hydrodynamic_disturbance(plant, phi, jnp.array([0.0, omega]), 0.0)
    k = 0.5 * 1000.0 * 0.82 * 2 * 0.1 * abs(omega) * omega
    l1, l2 = 0.35, 0.31
    np.testing.assert_allclose(
        tau, [k * (l1 * np.cos(0.7) * l2**3 / 3 + l2**4 / 4), k * l2**4 / 4], rtol=1e-13
    )
    # joint 1 alone: link 1 rotates about the origin (k l1⁴/4 from link 1) and link 2 both moves and rotates
    tau1 = P.hydrodynamic_disturbance(plant, jnp.array([0.2, 0.0]), jnp.array([omega, 0.0]), 0.0)
    # φ2 = 0: the arm is one straight rod of length l1 + l2 rotating about the origin
    np.testing.assert_allclose(tau1[0], k * (l1 + l2) ** 4 / 4, rtol=1e-13)


def _numpy_strip(phi, dphi, v_w, rho=1000.0, cd=0.82, radius=(0.1, 0.1), length=(0.35, 0.31)):
    """Independent twin: the cross-flow integral by adaptive quadrature (scipy.integrate.quad) on
    positions and velocities of points written from scratch."""
    a1, a12 = phi[0], phi[0] + phi[1]
    e1, e2 = np.array([np.cos(a1), np.sin(a1)]), np.array([np.cos(a12), np.sin(a12)])
    n1, n2 = np.array([-e1[1], e1[0]]), np.array([-e2[1], e2[0]])
    out = np.zeros(2)
    for link in (0, 1):

        def point(s):
            if link == 0:
                dp = np.stack([s * n1, np.zeros(2)], axis=1)  # ∂p/∂φ, columns per joint
            else:
                dp = np.stack([length[0] * n1 + s * n2, s * n2], axis=1)
            return dp

        nrm = n1 if link == 0 else n2
        for j in (0, 1):

            def integrand(s):
                dp = point(s)
                u = dp @ dphi - v_w
                un = u @ nrm
                force = 0.5 * rho * cd * 2 * radius[link] * abs(un) * un * nrm
                return dp[:, j] @ force

            out[j] += quad(integrand, 0.0, length[link], epsabs=1e-13, epsrel=1e-12, limit=200)[0]
    return out


def test_strip_drag_matches_numpy_twin_and_converges_in_points(rng):
    """With a current the integrand has |·| kinks, so Gauss–Legendre converges (not exactly): the
    error falls as the number of points grows, and 32 points match the adaptive NumPy integral."""
    t = 40.0  # after the current step: 1.5 m/s along +x
    v_w = np.array([1.5, 0.0])
    kinked, table = 0, []
    for _ in range(12):
        # joint speeds up to 8 rad/s: the normal relative speed changes sign along a link
        phi, dphi = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-8, 8, 2)
        ref = _numpy_strip(phi, dphi, v_w)
        errs = []
        for k in (2, 4, 8, 16, 32):
            tau = P.hydrodynamic_disturbance(strip_plant(k), jnp.asarray(phi), jnp.asarray(dphi), t)
            errs.append(float(np.max(np.abs(np.asarray(tau) - ref))) / float(np.max(np.abs(ref))))
        table.append(errs)
        assert errs[-1] < 2e-3, errs
        if errs[0] > 1e-8:  # a kink inside a link: convergence, not exactness
            kinked += 1
            assert errs[-1] < errs[0] / 10 and errs[-2] < errs[0], errs
    assert kinked >= 3
    # docs/guide/robust.md's medians (2, 4, 8, 16, 32 nodes: 9.7e-2, 6.4e-3, 6.1e-4, 6.9e-5, 3.2e-6), within 3×
    median = np.median(np.array(table), axis=0)
    assert np.all(median < 3 * np.array([9.7e-2, 6.4e-3, 6.1e-4, 6.9e-5, 3.2e-6])), median
    # a flow with no sign change along either link is smooth: 8 points are exact to 1e-10
    phi, dphi = np.array([np.pi / 2, 0.0]), np.array([0.1, 0.0])  # arm vertical, current across it
    ref = _numpy_strip(phi, dphi, v_w)
    tau = P.hydrodynamic_disturbance(strip_plant(8), jnp.asarray(phi), jnp.asarray(dphi), t)
    np.testing.assert_allclose(tau, ref, rtol=1e-10)


def test_strip_drag_dissipates_in_still_water(rng):
    plant = strip_plant(8, **STILL)
    for _ in range(20):
        phi, dphi = jnp.asarray(rng.uniform(-3, 3, 2)), jnp.asarray(rng.uniform(-3, 3, 2))
        assert float(-P.hydrodynamic_disturbance(plant, phi, dphi, 0.0) @ dphi) <= 1e-14


@pytest.mark.slow
def test_strip_and_lumped_are_close_but_not_equal_for_the_paper_gains():
    base = {"task": {"duration": 2.0, "eval_window": 1.0}}
    lumped = jaxuw.simulate(jaxuw.PAPER_GA, config=from_dict(base), trace=True)
    strip = jaxuw.simulate(
        jaxuw.PAPER_GA, config=from_dict({**base, "plant": {"drag_model": "strip"}}), trace=True
    )
    assert not strip.diverged
    a, b = np.abs(lumped.trace["f_dis"]).max(axis=0), np.abs(strip.trace["f_dis"]).max(axis=0)
    # strip theory lowers the peak drag torque (docs/guide/robust.md: −28 % / −18 % over 60 s; −23 % / −25 % here, 2 s)
    assert np.all(b > 0.65 * a) and np.all(b < 0.9 * a), b / a


def test_strip_settings_are_validated():
    with pytest.raises(ConfigError, match="plant.drag_model"):
        from_dict({"plant": {"drag_model": "cfd"}})
    with pytest.raises(ConfigError, match="plant.strip_points"):
        from_dict({"plant": {"strip_points": 0}})


def test_added_mass_coefficient_scales_only_the_added_mass():
    base = as_arrays(Plant(), jnp.float64)
    double = dataclasses.replace(base, ca=jnp.asarray(2.0))
    mp0, mp2 = mass_properties(base), mass_properties(double)
    np.testing.assert_allclose(mp2.m - mp0.m, mp0.b)  # one more ρV of added mass
    np.testing.assert_allclose(mp2.b, mp0.b)  # buoyancy unchanged
    jax.block_until_ready(mp2.m)

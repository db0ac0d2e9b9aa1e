"""The controller's equations in the closed loop (docs/MODEL.md §3) and agreement with the NumPy twin."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxuw.config.controller import Controller
from jaxuw.config.params import PAPER_GA, Plant, Task
from jaxuw.control import controller as C
from jaxuw.model.task import desired_trajectory
from jaxuw.sim.closed_loop import ClosedLoopState, closed_loop_derivative, initial_state
from jaxuw.sim.simulate import as_arrays
from tests import numpy_twin as twin
from tests.conftest import random_gains

PLANT = as_arrays(Plant(), jnp.float64)
TASK = as_arrays(Task(), jnp.float64)


def random_state(rng, n_nodes=128):
    return ClosedLoopState(
        jnp.asarray(rng.uniform(-3, 3, 2)),
        jnp.asarray(rng.uniform(-2, 2, 2)),
        C.NNDOState(jnp.asarray(rng.normal(0, 0.05, (2, n_nodes))), jnp.asarray(rng.normal(0, 2, 2))),
    )


def one(g, i):
    return jax.tree_util.tree_map(lambda a: jnp.asarray(a[i]), g)


deriv = jax.jit(closed_loop_derivative, static_argnames=("ctrl",))


def test_do_error_identity_paper_reference(rng):
    """f̃_T = e1 + (K2 + C_c) e2 + M_c ė2 under the `paper` reference (docs/MODEL.md §3)."""
    ctrl = Controller(do_error="paper")
    cen = jnp.asarray(C.rbf_centres(ctrl, 2))
    gains = random_gains(rng, 20)
    for i in range(20):
        g, x, t = one(gains, i), random_state(rng), rng.uniform(0, 60)
        dx, sig = deriv(t, x, g, PLANT, TASK, ctrl, cen)
        err = C.tracking_errors(g, desired_trajectory(TASK, t), x.phi, x.dphi)
        mc, cc = C.nominal_model(ctrl, t)
        de2 = dx.dphi - err.dalpha
        expected = err.e1 + (g.K2 + cc) * err.e2 + mc * de2
        np.testing.assert_allclose(sig.ftilde, expected, rtol=1e-10, atol=1e-9)


def test_drag_reference_is_error_against_f_dis(rng):
    ctrl = Controller(do_error="drag")
    cen = jnp.asarray(C.rbf_centres(ctrl, 2))
    g, x, t = PAPER_GA, random_state(rng), 12.3
    _, sig = deriv(t, x, as_arrays(g, jnp.float64), PLANT, TASK, ctrl, cen)
    np.testing.assert_allclose(sig.ftilde, sig.fhat - sig.f_dis, rtol=1e-14)


def test_initial_observer_estimate_is_zero():
    g = as_arrays(PAPER_GA, jnp.float64)
    x0 = initial_state(g, PLANT, TASK, Controller())
    err = C.tracking_errors(g, desired_trajectory(TASK, 0.0), x0.phi, x0.dphi)
    np.testing.assert_allclose(C.disturbance_observer(g, x0.ctrl.e3hat, err.e2), 0.0, atol=1e-15)
    assert float(jnp.abs(x0.ctrl.W).max()) == 0.0


#: A plant off every open choice of the paper (docs/MODEL.md §1: C_a, link inertia, weight, drag area).
VARIANT = dict(ca=0.6, inertia_factor=1.0 / 12.0, net_weight=1.0, drag_area="disc", cd=0.3)


@pytest.mark.parametrize("do_error,variant", [("paper", False), ("drag", False), ("paper", True)])
def test_closed_loop_derivative_matches_numpy_twin(rng, do_error, variant):
    """JAX ẋ and signals agree with the independent NumPy implementation to ~1e-12 (float64), for the
    paper's plant and for one with every calibration option changed (``VARIANT``)."""
    ctrl = Controller(do_error=do_error)
    plant = as_arrays(Plant(**VARIANT), jnp.float64) if variant else PLANT
    P = dict(twin.PLANT, **VARIANT) if variant else twin.PLANT
    cen = jnp.asarray(C.rbf_centres(ctrl, 2))
    np.testing.assert_array_equal(np.asarray(cen), twin.centres())
    gains = random_gains(rng, 30)
    for i in range(30):
        g, x, t = one(gains, i), random_state(rng), float(rng.uniform(0, 60))
        dx, sig = deriv(t, x, g, plant, TASK, ctrl, cen)
        gd = {k: np.asarray(getattr(gains, k))[i : i + 1] for k in ("K1", "K2", "psi", "mu", "B", "gamma")}
        (dq, ddq, dW, de3), (e1, ft, tau) = twin.closed_loop_rhs(
            t,
            np.asarray(x.phi)[None],
            np.asarray(x.dphi)[None],
            np.asarray(x.ctrl.W).T[None],
            np.asarray(x.ctrl.e3hat)[None],
            gd,
            P,
            do_error=do_error,
        )
        for a, b in [
            (dx.phi, dq),
            (dx.dphi, ddq),
            (dx.ctrl.W.T, dW),
            (dx.ctrl.e3hat, de3),
            (sig.e1, e1),
            (sig.ftilde, ft),
            (sig.tau, tau),
        ]:
            b = np.asarray(b)[0]
            scale = max(1.0, np.abs(b).max())
            np.testing.assert_allclose(np.asarray(a), b, rtol=0, atol=1e-12 * scale)


def test_rbf_basis_values():
    h = jnp.arange(8.0) / 10
    cen = jnp.asarray(C.rbf_centres(Controller(n_nodes=5), 2))
    theta = C.rbf_basis(h, cen, 2.0)
    expected = [np.exp(-np.sum((np.arange(8) / 10 - c) ** 2) / 4.0) for c in np.linspace(-3, 3, 5)]
    np.testing.assert_allclose(theta, expected, rtol=1e-14)


@pytest.mark.parametrize("layout", ["diagonal", "grid", "halton", "random"])
def test_centre_layouts(layout):
    ctrl = Controller(n_nodes=64, centres=layout)
    cen = C.rbf_centres(ctrl, 2)
    assert cen.shape == (64, 8)
    assert cen.min() >= -3 and cen.max() <= 3
    assert len(np.unique(cen, axis=0)) == 64


def test_adaptive_law_columns():
    g = as_arrays(PAPER_GA, jnp.float64)
    theta = jnp.linspace(0.1, 1.0, 4)
    e2 = jnp.array([0.2, -0.3])
    W = jnp.ones((2, 4))  # stored as Ŵᵀ: row j is the paper's column Ŵ_j
    dW = C.adaptive_law(g, theta, e2, W)
    for j in range(2):
        np.testing.assert_allclose(dW[j], -470 * (theta * e2[j] + g.gamma[j] * abs(e2[j]) * W[j]))


def test_diagonal_fast_path_matches_general_basis(rng):
    cen = jnp.asarray(C.rbf_centres(Controller(), 2))
    for _ in range(50):
        h = jnp.asarray(rng.normal(0, 3, 8))
        mu = float(rng.uniform(1, 511))
        fast = C.rbf_basis_diagonal(*C.rbf_input_sums(list(h)), cen[:, 0], 1.0 / mu**2, 8)
        np.testing.assert_allclose(fast, C.rbf_basis(h, cen, mu), rtol=1e-13)


def test_closed_loop_same_with_general_centre_code_path(rng):
    """The diagonal fast path and the general distance code give the same ẋ (same centres)."""

    g = as_arrays(PAPER_GA, jnp.float64)
    cen = jnp.asarray(C.rbf_centres(Controller(), 2))
    x, t = random_state(rng), 7.0
    fast, _ = deriv(t, x, g, PLANT, TASK, Controller(), cen)
    general, _ = deriv(t, x, g, PLANT, TASK, Controller(centres="halton"), cen)  # halton → general code
    for a, b in zip(jax.tree_util.tree_leaves(fast), jax.tree_util.tree_leaves(general)):
        np.testing.assert_allclose(a, b, rtol=1e-11, atol=1e-12)

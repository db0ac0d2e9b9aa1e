"""The closed loop as one ODE in x = (φ, φ̇, Ŵ, ê3) (docs/MODEL.md §4).

:func:`closed_loop_derivative` evaluates plant and controller at one time and state and returns
ẋ together with the :class:`Signals` a trace or a metric needs. The controller is evaluated at every
integrator stage: τ is a function of (t, x), not held over a step.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxuw.control import controller as C
from jaxuw.model import plant as P
from jaxuw.model.task import desired_trajectory, initial_condition
from jaxuw.params import Controller, Gains, PDGains, Plant, Task


class ClosedLoopState(NamedTuple):
    """The scan's carried state: joint angles φ, rates φ̇ and the controller's state (Ŵᵀ, ê3).

    ``ctrl`` is an :class:`~jaxuw.control.controller.NNDOState` for ``nn-do`` and ``None`` for ``pd``.
    """

    phi: jnp.ndarray
    dphi: jnp.ndarray
    ctrl: C.NNDOState | None


class Signals(NamedTuple):
    """What happens at one (t, x): inputs, disturbance, estimates, errors (each shape (n,) or (2,))."""

    phi_d: jnp.ndarray  # desired angles, rad
    tau: jnp.ndarray  # joint torques, N·m
    f_dis: jnp.ndarray  # hydrodynamic disturbance torque, N·m
    fhat: jnp.ndarray  # DO estimate f̂_T, N·m (0 for PD)
    ftilde: jnp.ndarray  # DO estimation error f̃_T, N·m (docs/MODEL.md §3)
    e1: jnp.ndarray  # tracking error φ − φ_d, rad
    v_w: jnp.ndarray  # water current (x, y), m/s


AnyGains = Gains | PDGains


def depend_on_gains(gains, tree):
    """``tree`` with every leaf made to depend on the gains (+ where(True, 0, gain), not 0·gain, which would
    be NaN for an infinite gain): a scan carry whose leaves all start batched under ``vmap`` has its
    body batched once (a leaf that starts unbatched and becomes batched makes vmap's scan rule batch
    the body a second time)."""
    mark = jnp.where(True, 0.0, jnp.ravel(jax.tree_util.tree_leaves(gains)[0])[0])
    return jax.tree_util.tree_map(lambda a: a + mark.astype(a.dtype), tree)


def initial_state(gains: AnyGains, plant: Plant, task: Task, ctrl: Controller) -> ClosedLoopState:
    """x(0): φ(0), φ̇(0) from the task; Ŵ(0) = 0; ê3(0) = B e2(0) so that f̂_T(0) = 0 [decision]."""
    phi, dphi = initial_condition(task)
    if ctrl.kind == "pd":
        return ClosedLoopState(phi, dphi, None)
    err = C.tracking_errors(gains, desired_trajectory(task, 0.0), phi, dphi)
    W = jnp.zeros((phi.shape[0], ctrl.n_nodes), dtype=phi.dtype)
    return ClosedLoopState(phi, dphi, C.NNDOState(W, C.observer_gain_function(gains, err.e2)))


class ControllerTerms(NamedTuple):
    """What the NN-DO controller computes from one reading (t, φ, φ̇) and its state (Ŵᵀ, ê3)."""

    tau: jnp.ndarray  # the torque command, eq. 22, N·m
    ref: object  # the reference φ_d, φ̇_d, φ̈_d at t (:class:`~jaxuw.model.task.Reference`)
    err: C.TrackingErrors  # e1, α, e2, α̇ of the reading (eqs. 7–9)
    theta: jnp.ndarray  # (N,) the RBF basis Θ(h), eq. 13
    nn_out: jnp.ndarray  # Ŵᵀ Θ(h), N·m
    fhat: jnp.ndarray  # the DO estimate f̂_T, eq. 19, N·m
    mc: jnp.ndarray  # the nominal M_c(t) (scalar)
    cc: jnp.ndarray  # the nominal C_c(t) (scalar)


def nn_do_controller(
    t, phi, dphi, state: C.NNDOState, gains: Gains, task: Task, ctrl: Controller, centres, ref=None
) -> ControllerTerms:
    """The NN-DO controller's output at time t for the reading (φ, φ̇): eqs. 7–9, 13, 19 and 22.
    ``ref``: the reference at t if the caller has it. Continuous loop: the true state; sampled loop
    (:mod:`jaxuw.sim.sampled`): the sensors' reading."""
    if ref is None:
        ref = desired_trajectory(task, t)
    mc, cc = C.nominal_model(ctrl, t)
    err = C.tracking_errors(gains, ref, phi, dphi)
    h = C.rbf_input(phi, dphi, err.alpha, err.dalpha)
    if ctrl.centres == "diagonal":  # centres[:, 0] holds the c_i
        theta = C.rbf_basis_diagonal(*C.rbf_input_sums(h), centres[:, 0], 1.0 / gains.mu**2, len(h))
    else:
        theta = C.rbf_basis(jnp.stack(h), centres, gains.mu)
    nn_out = state.W @ theta  # Ŵᵀ Θ
    fhat = C.disturbance_observer(gains, state.e3hat, err.e2)
    return ControllerTerms(C.control_law(gains, cc, err, nn_out, fhat), ref, err, theta, nn_out, fhat, mc, cc)


def pd_controller(gains: PDGains, ref, phi, dphi):
    """The PD baseline's torque from a reading (φ, φ̇) and the reference at its time (paper §5):
    τ = −Kp (φ − φ_d) − Kv (φ̇ − φ̇_d)."""
    return C.pd_control(gains, phi - ref.phi, dphi - ref.dphi)


def pd_signals(ref, phi, tau, arm: P.InWater) -> Signals:
    """The PD loop's Signals at the true φ: no observer (f̂_T = 0) and no network, so f_T = f_dis and
    f̃_T = −f_dis."""
    return Signals(ref.phi, tau, arm.f_dis, jnp.zeros_like(tau), -arm.f_dis, phi - ref.phi, arm.v_w)


def controller_rates(gains: Gains, terms: ControllerTerms, state: C.NNDOState, tau, dphi) -> C.NNDOState:
    """(dŴᵀ/dt, dê3/dt) of the controller's state (eqs. 14, 20) given the torque τ the observer sees and
    the velocity reading φ̇."""
    return C.NNDOState(
        C.adaptive_law(gains, terms.theta, terms.err.e2, state.W),
        C.disturbance_observer_dynamics(gains, terms.mc, terms.cc, tau, dphi, terms.fhat),
    )


def closed_loop_derivative(
    t, x: ClosedLoopState, gains: AnyGains, plant: Plant, task: Task, ctrl: Controller, centres
):
    """ẋ = f(t, x) of plant (eq. 4) + controller (eqs. 13, 14, 17–20, 22); returns (ẋ, Signals).

    DO error f̃_T: :func:`jaxuw.control.controller.observer_error`. The PD baseline has no observer and no
    network (δ = 0, so f_T = f_dis): its f̃_T = −f_dis under either reference.
    """
    ref = desired_trajectory(task, t)
    if ctrl.kind == "pd":
        tau = pd_controller(gains, ref, x.phi, x.dphi)
        arm = P.arm_in_water(plant, t, x.phi, x.dphi, tau)
        return ClosedLoopState(x.dphi, arm.ddphi, None), pd_signals(ref, x.phi, tau, arm)

    c = nn_do_controller(t, x.phi, x.dphi, x.ctrl, gains, task, ctrl, centres, ref)
    arm = P.arm_in_water(plant, t, x.phi, x.dphi, c.tau)
    rates = controller_rates(gains, c, x.ctrl, c.tau, x.dphi)
    ftilde = C.observer_error(
        ctrl.do_error, c.fhat, c.tau, c.cc, c.mc, x.dphi, arm.ddphi, c.err.dalpha, c.nn_out, arm.f_dis
    )
    sig = Signals(ref.phi, c.tau, arm.f_dis, c.fhat, ftilde, c.err.e1, arm.v_w)
    return ClosedLoopState(x.dphi, arm.ddphi, rates), sig

"""The controllers as every loop runs them, composed from the equations of
:mod:`jaxuw.control.controller`: the NN-DO controller's output and state rates from one reading, the
PD law, and the :class:`Signals` each reports. The continuous loop (:mod:`jaxuw.sim.closed_loop`)
calls them on the true state, the sampled loop (:mod:`jaxuw.sim.sampled`) on the sensors' reading;
the fused step (:mod:`jaxuw.sim.kernel`) calls the same equations on one joint's scalars."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from jaxuw.config.controller import Controller
from jaxuw.config.params import Gains, PDGains, Task
from jaxuw.control import controller as C
from jaxuw.model import plant as P
from jaxuw.model.task import desired_trajectory


class Signals(NamedTuple):
    """What happens at one (t, x): inputs, disturbance, estimates, errors (each shape (n,) or (2,))."""

    phi_d: jnp.ndarray  # desired angles, rad
    tau: jnp.ndarray  # joint torques, N·m
    f_dis: jnp.ndarray  # hydrodynamic disturbance torque, N·m
    fhat: jnp.ndarray  # DO estimate f̂_T, N·m (0 for PD)
    ftilde: jnp.ndarray  # DO estimation error f̃_T, N·m (docs/MODEL.md §3)
    e1: jnp.ndarray  # tracking error φ − φ_d, rad
    v_w: jnp.ndarray  # water current (x, y), m/s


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
    return C.pd_control(gains, C.position_error(ref, phi), dphi - ref.dphi)


def pd_signals(ref, phi, tau, arm: P.InWater) -> Signals:
    """The PD loop's Signals at the true φ: no observer (f̂_T = 0) and no network, so f_T = f_dis and
    f̃_T = −f_dis."""
    e1 = C.position_error(ref, phi)
    return Signals(ref.phi, tau, arm.f_dis, jnp.zeros_like(tau), -arm.f_dis, e1, arm.v_w)


def controller_rates(gains: Gains, terms: ControllerTerms, state: C.NNDOState, tau, dphi) -> C.NNDOState:
    """(dŴᵀ/dt, dê3/dt) of the controller's state (eqs. 14, 20) given the torque τ the observer sees and
    the velocity reading φ̇."""
    return C.NNDOState(
        C.adaptive_law(gains, terms.theta, terms.err.e2, state.W),
        C.disturbance_observer_dynamics(gains, terms.mc, terms.cc, tau, dphi, terms.fhat),
    )


def nn_do_signals(ctrl: Controller, c: ControllerTerms, err: C.TrackingErrors, tau, dphi, arm: P.InWater):
    """The NN-DO loop's Signals at t: the reference, the applied torque τ, the arm's disturbance and
    current, the observer's estimate and its error f̃_T (:func:`jaxuw.control.controller.observer_error`
    with the true velocity φ̇ and acceleration, and α̇ of ``err``), and e1 of ``err``. ``err``: the
    tracking errors of the true state (the continuous loop's are those of its reading, ``c.err``)."""
    ftilde = C.observer_error(
        ctrl.do_error, c.fhat, tau, c.cc, c.mc, dphi, arm.ddphi, err.dalpha, c.nn_out, arm.f_dis
    )
    return Signals(c.ref.phi, tau, arm.f_dis, c.fhat, ftilde, err.e1, arm.v_w)

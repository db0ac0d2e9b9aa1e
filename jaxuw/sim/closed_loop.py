"""The closed loop as one ODE in x = (φ, φ̇, Ŵ, ê3) (docs/MODEL.md §4).

:func:`closed_loop_derivative` evaluates plant and controller (:mod:`jaxuw.control.laws`) at one time
and state and returns ẋ together with the :class:`~jaxuw.control.laws.Signals` a trace or a metric
needs. The controller is evaluated at every integrator stage: τ is a function of (t, x), not held
over a step.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxuw.config.controller import Controller
from jaxuw.config.params import Gains, PDGains, Plant, Task
from jaxuw.control import controller as C
from jaxuw.control.laws import (
    Signals,
    controller_rates,
    nn_do_controller,
    nn_do_signals,
    pd_controller,
    pd_signals,
)
from jaxuw.model import plant as P
from jaxuw.model.task import desired_trajectory, initial_condition

__all__ = [
    "AnyGains",
    "ClosedLoopState",
    "Signals",
    "closed_loop_derivative",
    "depend_on_gains",
    "initial_state",
]


class ClosedLoopState(NamedTuple):
    """The scan's carried state: joint angles φ, rates φ̇ and the controller's state (Ŵᵀ, ê3).

    ``ctrl`` is an :class:`~jaxuw.control.controller.NNDOState` for ``nn-do`` and ``None`` for ``pd``.
    """

    phi: jnp.ndarray
    dphi: jnp.ndarray
    ctrl: C.NNDOState | None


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
    return ClosedLoopState(x.dphi, arm.ddphi, rates), nn_do_signals(ctrl, c, c.err, c.tau, x.dphi, arm)

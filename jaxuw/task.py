"""The tracking task: the desired joint trajectory (docs/MODEL.md §2)."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from jaxuw.params import Task


class Reference(NamedTuple):
    """Desired position, velocity and acceleration at one time, each of shape (n,)."""

    phi: jnp.ndarray
    dphi: jnp.ndarray
    ddphi: jnp.ndarray


def desired_trajectory(task: Task, t) -> Reference:
    """φ_d = o + a sin(ωt + p), φ̇_d = aω cos(ωt + p), φ̈_d = −aω² sin(ωt + p) (analytic).

    The defaults give the paper's φ_d = (3 sin 0.5t, 3 cos 0.5t).
    """
    a, w = jnp.asarray(task.amplitude), jnp.asarray(task.frequency)
    arg = w * t + jnp.asarray(task.phase)
    s, c = jnp.sin(arg), jnp.cos(arg)
    return Reference(jnp.asarray(task.offset) + a * s, a * w * c, -a * w * w * s)


def initial_condition(task: Task):
    """(φ(0), φ̇(0)): φ(0) = φ_d(0) unless ``task.phi0`` is given [docs/MODEL.md decision]."""
    ref = desired_trajectory(task, 0.0)
    phi0 = ref.phi if task.phi0 is None else jnp.asarray(task.phi0, dtype=ref.phi.dtype)
    return phi0, jnp.asarray(task.dphi0, dtype=ref.phi.dtype)

r"""A differentiable surrogate of the fitness, for gradient-based tuning through the rollout.

Eq. 40 is a sum of maxima over the evaluation window: its gradient is that of one time step. The
surrogate replaces each maximum by a p-mean (a soft maximum that tends to the maximum as p → ∞):

.. math:: \tilde F = \sum_j w_j \Big(\tfrac1K \sum_{k \in \text{window}} |e_{1,j}(t_k)|^p\Big)^{1/p}
                   + \sum_j \Big(\tfrac1K \sum_{k} |\tilde f_{T,j}(t_k)|^p\Big)^{1/p}

(w = (1, …, 1, 2) as in eq. 40) and is minimised as log F̃ (scale-free: the errors span 1e-9 to
1e-1). The same scan also returns the exact :class:`~jaxuw.sim.metrics.Metrics`, so each gradient
iteration reports the true fitness of its iterates. The scan body is wrapped in
``jax.checkpoint``, so reverse mode stores only the carried state per step (≈ 2 KB for the paper's
N = 128), not every RK4 stage.
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxuw.config.controller import Controller
from jaxuw.config.params import Plant, Task
from jaxuw.config.sim import SimSettings
from jaxuw.sim.loop import effort_rms, window_metrics
from jaxuw.sim.metrics import tracking_weights
from jaxuw.sim.rollout import clock


def rollout_surrogate(gains, plant: Plant, task: Task, ctrl: Controller, sim: SimSettings, p: float = 8.0):
    """Returns ``(log F̃, Metrics)`` for one gain set; differentiable in ``gains`` (and the plant).

    Integrated on the uniform grid of ``sim.dt`` whatever ``sim.policy`` says (the surrogate sums
    over every window step), with the rollouts' one scan body (:class:`~jaxuw.sim.loop.Body`)
    and the p-sums as its reducer; a sampled controller on its sample grid
    (:class:`~jaxuw.sim.sampled.SampledLoop`: the quantisation passes no gradient, the torque limit
    none where it clips). With ``task.effort_weight > 0`` F̃ adds the effort term of the fitness."""

    def p_sums(acc, sig, in_window, h):
        se1, sft = acc
        return (
            se1 + jnp.where(in_window, (sig.e1 * sig.e1) ** (p / 2), 0.0),
            sft + jnp.where(in_window, (sig.ftilde * sig.ftilde) ** (p / 2), 0.0),
        )

    c = clock(gains, plant, task, ctrl, sim, uniform=True)
    carry = c.scan(c.carry(acc_like=2), reduce=p_sums, checkpoint=True)
    metrics = window_metrics(carry, task, c.window_weight, c.sum_scale)
    (se1, sft), count = carry.acc, c.window_samples  # the window's samples, the final one included
    soft = jnp.sum(tracking_weights(metrics.max_abs_e1) * (se1 / count) ** (1 / p)) + jnp.sum(
        (sft / count) ** (1 / p)
    )
    if task.effort_weight > 0:
        soft = soft + task.effort_weight * jnp.sum(effort_rms(carry, c.window_weight))
    return jnp.log(soft), metrics


__all__ = ["rollout_surrogate"]

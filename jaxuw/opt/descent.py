r"""Gradient descent through the rollout (optax Adam) as an ask/tell strategy.

P starting points are drawn like random search; each is optimised on z ∈ ℝ^d with
genes = lo + (hi − lo)·σ(z) (the box by reparametrisation), minimising the smooth surrogate of
:mod:`jaxuw.sim.gradient` (log of p-means of the window errors, p = :data:`jaxuw.sim.evaluator.SURROGATE_P`), differentiated
through the whole ``lax.scan`` rollout. ``ask`` returns the genes of the current z; the evaluator
(:class:`~jaxuw.sim.evaluator.PopulationEvaluator` with ``program="surrogate"``) returns the true
metrics of every candidate and ∂ log F̃ / ∂gains; ``tell`` applies the chain rule through
∂gains/∂genes (:meth:`GradientDescent.gains_jacobian`) and ∂genes/∂z = (hi − lo) σ(z)(1 − σ(z)), and one Adam step
(learning rate ``GRADIENT_LR``). A candidate whose gradient or surrogate is not finite keeps its z
and its Adam moments.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxuw.config import Config
from jaxuw.extras import require
from jaxuw.opt import ga as GA
from jaxuw.opt.search import GeneStrategy, RandomSearch

GRADIENT_LR = 0.2


class GradientState(NamedTuple):
    iteration: np.ndarray  # () int64
    z: np.ndarray  # (P, d) unconstrained parameters
    adam: Any  # optax.adam's state, its leaves as host arrays


def _sigmoid(z):
    return 1.0 / (1.0 + np.exp(-z))


class GradientDescent(GeneStrategy):
    name = "gradient"
    program = "surrogate"  # value_and_grad of the surrogate (jaxuw.sim.gradient), with the true metrics

    def __init__(self, cfg: Config, learning_rate: float = GRADIENT_LR):
        super().__init__(cfg)
        self.optax = require("optax", "--method gradient")
        self.opt = self.optax.adam(learning_rate)
        self._jacobian = None

    def init(self, seed: int) -> GradientState:

        rs = RandomSearch(self.cfg)
        genes0, _ = rs.ask(rs.init(seed))
        u = np.clip((genes0 - self.lo) / (self.hi - self.lo), 1e-3, 1 - 1e-3)
        z = np.log(u / (1 - u))
        with jax.enable_x64(True):
            adam = jax.tree_util.tree_map(np.asarray, self.opt.init(z))
        return GradientState(np.int64(0), z, adam)

    def ask(self, state: GradientState):
        return self.lo + (self.hi - self.lo) * _sigmoid(state.z), state

    def tell(self, state: GradientState, candidates, fitness, results) -> GradientState:

        grad_gains, loss = np.asarray(results["grad"], np.float64), np.asarray(results["loss"], np.float64)
        with np.errstate(invalid="ignore"):  # a non-finite gradient is masked below
            grad = np.einsum("mi,mij->mj", grad_gains, self.gains_jacobian(candidates))
        ok = np.all(np.isfinite(grad), axis=1) & np.isfinite(loss)
        s = _sigmoid(state.z)
        g_z = np.where(ok[:, None], grad * (self.hi - self.lo) * s * (1 - s), 0.0)
        with jax.enable_x64(True):
            adam = jax.tree_util.tree_map(jnp.asarray, state.adam)
            upd, new = self.opt.update(jnp.asarray(g_z), adam, jnp.asarray(state.z))
            z_new = np.asarray(self.optax.apply_updates(jnp.asarray(state.z), upd))
            new = jax.tree_util.tree_map(np.asarray, new)

        def keep(a, b):
            if a.ndim >= 1 and a.shape[:1] == ok.shape:
                return np.where(ok.reshape((-1,) + (1,) * (a.ndim - 1)), a, b)
            return a

        return GradientState(
            np.int64(int(state.iteration) + 1),
            np.where(ok[:, None], z_new, state.z),
            jax.tree_util.tree_map(keep, new, state.adam),
        )

    def gains_jacobian(self, genes) -> np.ndarray:
        """∂gains/∂genes (m, 5 + n, d) at continuous gene levels ``genes`` (m, d), gains in chromosome
        order (each gain's ``ga.genes`` range and scale included)."""
        with jax.enable_x64(True):
            if self._jacobian is None:  # compiled once per strategy, not once per iteration
                ga = self.cfg.ga

                def vector(v):
                    return GA.genes_to_gains(v[None, :], ga, jnp).as_vector(jnp)[0]

                self._jacobian = jax.jit(jax.vmap(jax.jacfwd(vector)))
            return np.asarray(self._jacobian(jnp.asarray(genes, jnp.float64)))

r"""Gradient descent through the rollout (optax Adam) as an ask/tell strategy.

P starting points are drawn like random search; each is optimised on z ∈ ℝ^d with
genes = lo + (hi − lo)·σ(z) (the box by reparametrisation), minimising the smooth surrogate of
:mod:`jaxuw.sim.gradient` (log of p-means of the window errors, p = ``SURROGATE_P``), differentiated
through the whole ``lax.scan`` rollout. ``ask`` returns the genes of the current z; the evaluator
(:class:`GradientEvaluator`) returns the true metrics of every candidate and ∂ log F̃ / ∂genes;
``tell`` applies the chain rule ∂genes/∂z = (hi − lo) σ(z)(1 − σ(z)) and one Adam step
(learning rate ``GRADIENT_LR``). A candidate whose gradient or surrogate is not finite keeps its z
and its Adam moments.
"""

from __future__ import annotations

import time
from typing import Any, Dict, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from jaxuw.config import Config, ConfigError
from jaxuw.extras import require
from jaxuw.opt import ga as GA
from jaxuw.opt.evaluator import gather, global_array, local_devices
from jaxuw.opt.search import GeneStrategy, RandomSearch
from jaxuw.run import compile_cache
from jaxuw.sim.gradient import rollout_surrogate
from jaxuw.sim.simulate import as_arrays, dtype_of, precision_context

GRADIENT_LR = 0.2
SURROGATE_P = 8.0


class GradientState(NamedTuple):
    iteration: np.ndarray   # () int64
    z: np.ndarray           # (P, d) unconstrained parameters
    adam: Any               # optax.adam's state, its leaves as host arrays


def _sigmoid(z):
    return 1.0 / (1.0 + np.exp(-z))


class GradientDescent(GeneStrategy):
    name = "gradient"

    def __init__(self, cfg: Config, learning_rate: float = GRADIENT_LR):
        super().__init__(cfg)
        self.optax = require("optax", "--method gradient")
        self.opt = self.optax.adam(learning_rate)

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

        grad, loss = np.asarray(results["grad"], np.float64), np.asarray(results["loss"], np.float64)
        ok = np.all(np.isfinite(grad), axis=1) & np.isfinite(loss)
        s = _sigmoid(state.z)
        g_z = np.where(ok[:, None], grad * (self.hi - self.lo) * s * (1 - s), 0.0)
        with jax.enable_x64(True):
            adam = jax.tree_util.tree_map(jnp.asarray, state.adam)
            upd, new = self.opt.update(jnp.asarray(g_z), adam, jnp.asarray(state.z))
            z_new = np.asarray(self.optax.apply_updates(jnp.asarray(state.z), upd))
            new = jax.tree_util.tree_map(np.asarray, new)
        keep = lambda a, b: np.where(ok.reshape((-1,) + (1,) * (a.ndim - 1)), a, b) if a.ndim >= 1 and a.shape[:1] == ok.shape else a  # noqa: E731
        return GradientState(np.int64(int(state.iteration) + 1), np.where(ok[:, None], z_new, state.z),
                             jax.tree_util.tree_map(keep, new, state.adam))

    def evaluator(self, scenarios=None):
        if scenarios is not None:

            raise ConfigError("--scenarios: the gradient method tunes on the nominal scenario only")
        return GradientEvaluator(self.cfg, self.popsize)


class GradientEvaluator:
    """Metrics, log F̃ (``loss``) and ∂ log F̃ / ∂genes (``grad``) of a batch of gene levels in one
    compiled ``jit(vmap(value_and_grad))`` call, sharded over ``evaluator.devices`` like the GA's evaluator."""

    def __init__(self, cfg: Config, batch: int):


        self.cfg, self.n_traces, self.n_loaded, self.n_fallback = cfg, 0, 0, 0
        self.devices = local_devices(cfg.evaluator)
        nd = len(self.devices)
        self.batch = -(-batch // nd) * nd
        ctrl, sim = cfg.controller, cfg.sim
        mesh = Mesh(np.array(self.devices), ("population",))
        self._sharded = NamedSharding(mesh, PartitionSpec("population"))
        self._precision = lambda: precision_context(sim)
        with precision_context(sim):
            self._dt = dt = dtype_of(sim)
            plant, task = as_arrays(cfg.plant, dt), as_arrays(cfg.task, dt)

            def loss(genes):  # continuous levels, through each gain's range where ga.genes sets one
                return rollout_surrogate(GA.genes_to_gains(genes, cfg.ga, jnp), plant, task, ctrl, sim, SURROGATE_P)

            def batch_fn(genes):
                self.n_traces += 1
                (val, metrics), grad = jax.vmap(jax.value_and_grad(loss, has_aux=True))(genes)
                return val, metrics, grad

            batch_fn.__name__ = batch_fn.__qualname__ = compile_cache.program_name("gradient_batch")
            t0 = time.perf_counter()
            # the whole configuration and the exact plant/task arrays are in the key: plant, task and
            # the gene box are constants of this program
            key = compile_cache.key_for(self.devices, "GradientEvaluator", cfg,
                                        compile_cache.tree_digest((plant, task)), self.batch, SURROGATE_P)

            def lower():
                example = global_array(np.ones((self.batch, GA.n_genes(len(cfg.plant.m_dry))), dt), self._sharded)
                return jax.jit(batch_fn, in_shardings=(self._sharded,), out_shardings=self._sharded).lower(example)

            self._compiled, loaded = compile_cache.build(key, self.devices, lower)
            self.n_loaded = int(loaded)
            self.compile_s = time.perf_counter() - t0
        self._global = lambda a: global_array(np.asarray(a, dt), self._sharded)

    def __call__(self, genes) -> Dict[str, np.ndarray]:

        genes = np.asarray(genes, np.float64)
        m = len(genes)
        parts = []
        for lo in range(0, m, self.batch):
            chunk = genes[lo:lo + self.batch]
            n = len(chunk)
            if n < self.batch:
                chunk = np.concatenate([chunk, np.repeat(chunk[:1], self.batch - n, axis=0)])
            with self._precision():
                val, metrics, grad = self._compiled(self._global(chunk))
                out = {k: gather(v)[:n] for k, v in metrics._asdict().items()}
                out["loss"], out["grad"] = gather(val)[:n], gather(grad)[:n]
            parts.append(out)
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}

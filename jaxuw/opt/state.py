"""The strategy interface and its explicit state (evosax/optax style), host side.

Every tuner is a small object holding only its *static* settings (sizes, the search box), built
from a :class:`~jaxuw.config.Config`, with three methods around an explicit state::

    state = strategy.init(seed)                          # a NamedTuple of arrays, RNG included
    candidates, state = strategy.ask(state)             # (m, ...) candidates to evaluate
    state = strategy.tell(state, candidates, fitness, results)   # fitness (m,), +inf = diverged

``results`` is the evaluator's whole dict of per-candidate arrays (``fitness`` among them; the
gradient method's evaluator adds ``grad``). Nothing is hidden in the object: the same state gives
the same next ask, so a checkpoint of the state (:func:`state_arrays`) resumes a run bit for bit.
Besides, a strategy says how to turn candidates into gains (:meth:`gains`) and into the genes
(levels, (m, n + 5)) reported in ``best.json`` (:meth:`genes`), and what its evaluator is: ``program``
(``"metrics"``, or the gradient method's ``"surrogate"``), ``batch`` (the most candidates an
iteration asks to simulate) and ``precompile`` (every adaptive batch size compiled at the start).
The driver builds the evaluator (:func:`jaxuw.opt.driver.evaluator_of`) and writes the reports: a
strategy only asks and tells.

The NumPy generator enters the state as six ``uint64`` words (:func:`rng_array`), so a state is
arrays only and ``numpy.savez`` stores it as is.
"""

from __future__ import annotations

from typing import Any, Protocol

import jax
import numpy as np

_MASK = (1 << 64) - 1


def rng_array(rng: np.random.Generator) -> np.ndarray:
    """A PCG64 generator's complete state as six ``uint64`` words (state, increment, cached word)."""
    st = rng.bit_generator.state
    if st["bit_generator"] != "PCG64":
        raise ValueError(f"only PCG64 generators are supported (got {st['bit_generator']})")
    s, inc = st["state"]["state"], st["state"]["inc"]
    return np.array([s >> 64, s & _MASK, inc >> 64, inc & _MASK, st["has_uint32"], st["uinteger"]], np.uint64)


def rng_from(words) -> np.random.Generator:
    """The generator whose state :func:`rng_array` wrote (a fresh object: the state is not shared)."""
    w = [int(v) for v in np.asarray(words, np.uint64)]
    rng = np.random.Generator(np.random.PCG64())
    rng.bit_generator.state = {
        "bit_generator": "PCG64",
        "state": {"state": (w[0] << 64) | w[1], "inc": (w[2] << 64) | w[3]},
        "has_uint32": w[4],
        "uinteger": w[5],
    }
    return rng


def seeded(seed: int) -> np.ndarray:
    """:func:`rng_array` of ``numpy.random.default_rng(seed)``."""
    return rng_array(np.random.default_rng(seed))


def state_arrays(state) -> dict[str, np.ndarray]:
    """A state pytree as ``{"state_0": leaf, …}`` host arrays (leaf order of ``jax.tree_util``)."""
    return {f"state_{i}": np.asarray(leaf) for i, leaf in enumerate(jax.tree_util.tree_leaves(state))}


def state_from_arrays(template, arrays) -> Any:
    """The state :func:`state_arrays` wrote, with the structure (and leaf dtypes) of ``template``
    (e.g. ``strategy.init(seed)``); raises ``KeyError`` if a leaf is missing."""
    leaves, treedef = jax.tree_util.tree_flatten(template)
    new = [
        np.asarray(arrays[f"state_{i}"]).astype(np.asarray(t).dtype, copy=False) for i, t in enumerate(leaves)
    ]
    if f"state_{len(leaves)}" in arrays:
        raise KeyError(
            f"state_{len(leaves)} (the checkpoint's state has more leaves than {type(template).__name__})"
        )
    return jax.tree_util.tree_unflatten(treedef, new)


class Strategy(Protocol):
    """What :func:`jaxuw.opt.driver.drive` needs of a tuner (see the module docstring)."""

    name: str  # "ga", "random", "cmaes", "gradient"
    history_columns: tuple[str, ...]
    program: str  # the evaluator's program: "metrics" or "surrogate"
    precompile: bool  # compile every adaptive batch size at the start

    def init(self, seed: int) -> Any: ...

    def ask(self, state) -> tuple[np.ndarray, Any]: ...

    def tell(
        self, state, candidates: np.ndarray, fitness: np.ndarray, results: dict[str, np.ndarray]
    ) -> Any: ...

    def genes(self, candidates: np.ndarray) -> np.ndarray: ...

    def gains(self, candidates: np.ndarray): ...

    def best_fields(self, candidate: np.ndarray) -> dict[str, Any]: ...

    @property
    def batch(self) -> int: ...  # the most candidates an iteration asks to simulate

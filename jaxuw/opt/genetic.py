"""The paper's Gray-coded GA (docs/MODEL.md §5) as an ask/tell strategy; operators in :mod:`jaxuw.opt.ga`.

State (:class:`GAState`): the generator, the generation count, the last population and its
fitness, and the best chromosome so far (the elite). ``ask`` draws generation 0 with
:func:`~jaxuw.opt.ga.random_valid` and every later one with :func:`~jaxuw.opt.ga.next_population`
(selection, crossover, mutation, elitism), drawing the generator's numbers in a fixed order, so a
seed gives the same populations bit for bit (``tests/test_tune.py`` checks a stored run).
"""

from __future__ import annotations

import json
from typing import Any, NamedTuple

import numpy as np

from jaxuw.config import Config
from jaxuw.opt import ga as GA
from jaxuw.opt.state import rng_array, rng_from, seeded


class GAState(NamedTuple):
    rng: np.ndarray  # (6,) uint64: the PCG64 generator (jaxuw.opt.state.rng_array)
    generation: np.ndarray  # () int64: generations told so far
    population: np.ndarray  # (P, L) uint8: the last generation ((0, L) before the first)
    fitness: np.ndarray  # (P,) float64: its fitness
    best: np.ndarray  # (L,) uint8: the first chromosome with the lowest fitness so far
    best_fitness: np.ndarray  # () float64


class GeneticAlgorithm:
    """``ga.population`` chromosomes per generation; the evaluator simulates only new ones (the driver's cache)."""

    name = "ga"
    history_columns = ("generation", "best", "mean", "worst", "n_diverged", "n_evaluated", "wall_s")
    program, precompile = "metrics", True
    iteration_column = "generation"

    def __init__(self, cfg: Config):
        self.cfg = cfg
        self.n_links = len(cfg.plant.m_dry)
        self.code = GA.coding(cfg.ga, self.n_links)
        self.length = GA.chromosome_length(self.code, self.n_links)

    def init(self, seed: int) -> GAState:
        L = self.length
        return GAState(
            seeded(seed),
            np.int64(0),
            np.zeros((0, L), np.uint8),
            np.zeros(0),
            np.zeros(L, np.uint8),
            np.float64(np.inf),
        )

    def ask(self, state: GAState):
        rng = rng_from(state.rng)
        ga = self.cfg.ga
        if int(state.generation) == 0:
            pop = GA.random_valid(rng, ga.population, self.code, GA.n_genes(self.n_links))
        else:
            pop = GA.next_population(rng, state.population, state.fitness, state.best, ga, self.code)
        return pop, state._replace(rng=rng_array(rng))

    def tell(self, state: GAState, pop, fitness, results=None) -> GAState:
        fitness = np.asarray(fitness, np.float64)
        i = int(np.argmin(fitness))
        best, best_fit = state.best, state.best_fitness
        if int(state.generation) == 0 or fitness[i] < best_fit:  # ties: the earliest stays the elite
            best, best_fit = np.array(pop[i], np.uint8), np.float64(fitness[i])
        return state._replace(
            generation=np.int64(int(state.generation) + 1),
            population=np.asarray(pop, np.uint8),
            fitness=fitness,
            best=best,
            best_fitness=best_fit,
        )

    def genes(self, pop) -> np.ndarray:
        return GA.decode(np.asarray(pop), self.code)

    def gains(self, pop):
        return GA.genes_to_gains(self.genes(pop), self.cfg.ga)

    def best_fields(self, chrom) -> dict[str, Any]:
        return {"chromosome": GA.to_bitstring(chrom), "genes": [int(v) for v in self.genes(chrom)]}

    @property
    def batch(self) -> int:
        """Candidates an iteration may need simulated: the population, less the elite."""
        ga = self.cfg.ga
        return ga.population - 1 if ga.elitism else ga.population

    def state_of_old_checkpoint(self, z, log) -> GAState:
        """The state of a GA checkpoint of jaxuw 0.1, which holds the generator as JSON (``rng_state``)
        instead of the state arrays: the logged generations told again on that generator."""

        rng = np.random.default_rng()
        rng.bit_generator.state = json.loads(str(z["rng_state"]))
        state = self.init(0)._replace(rng=rng_array(rng))
        for pop, m in zip(log.candidates, log.metrics):
            state = self.tell(state, pop, m["fitness"])
        return state._replace(rng=rng_array(rng))

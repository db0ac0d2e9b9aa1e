r"""Random search and CMA-ES as ask/tell strategies on the GA's box of gene levels.

The box (:func:`gene_box`): levels 1 … 2^bits − 1 per gene (K2 from 2: the design condition
K2 > 1); a gain with a ``ga.genes`` range spans its levels from the first whose value meets the
design condition. Candidates are float levels (m, n + 5), turned into gains like the GA's genes.

**CMA-ES** (Hansen, *The CMA Evolution Strategy: A Tutorial*, 2016; its default parameters with
active covariance update) on x ∈ ℝ^d, evaluated at genes = lo + (hi − lo)·clip(x, 0, 1) and told
log fitness (the fitness spans decades) plus the penalty ‖x − clip(x, 0, 1)‖² (the box by repair
and penalty: optima on the box's faces — B at its top in every GA run — stay reachable, and the
mean cannot drift off where the fitness is flat). A diverged candidate is told the stand-in
log(2·|worst finite| + 1). λ = ``ga.population``, μ = ⌊λ/2⌋ positive log-weights and negative
ones for the worse half, σ0 = ``CMAES_SIGMA0``, m0 uniform in [0, 1]^d from the seed. With
C = B diag(D²) Bᵀ and y the ranked steps (x − m)/σ,

.. math::
    x_k = m + σ B D z_k,\quad z_k \sim N(0, I);\qquad
    m ← m + σ y_w,\ y_w = \textstyle\sum_{i \le μ} w_i y_{i:λ};

    p_σ ← (1 − c_σ) p_σ + \sqrt{c_σ(2 − c_σ)μ_{eff}}\, C^{-1/2} y_w,\quad
    σ ← σ \exp\big(\tfrac{c_σ}{d_σ}(\lVert p_σ\rVert / E\lVert N(0, I)\rVert − 1)\big);

    p_c ← (1 − c_c) p_c + h_σ \sqrt{c_c(2 − c_c)μ_{eff}}\, y_w,\quad
    C ← (1 + c_1 δ(h_σ) − c_1 − c_μ \textstyle\sum_i w_i) C + c_1 p_c p_cᵀ + c_μ \sum_{i \le λ} w_i^∘ y_{i:λ} y_{i:λ}ᵀ,

with δ(h_σ) = (1 − h_σ) c_c (2 − c_c) and w_i^∘ = w_i for w_i ≥ 0, w_i d / ‖C^{-1/2} y_{i:λ}‖² for
the negative ones.

[decision] Written here rather than taken from pycma: the state must be explicit arrays for the
driver's checkpoint and bit-exact resume, which pycma's object is not. pycma stays the oracle:
on a 7-d quadratic both need ≈ 1 000 evaluations to 1e-10 (``tests/test_strategies.py``); on the
tuners benchmark this version reaches 7.56e-6 at 160 and 480 simulations in all 5 seeds, pycma
9.1e-6 / 7.8e-6 (``benchmarks/tuners.py``, docs/performance.md).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from jaxuw.config import Config, ConfigError
from jaxuw.opt import ga as GA
from jaxuw.opt.state import rng_array, rng_from, seeded

CMAES_SIGMA0 = 0.3
HISTORY_COLUMNS = ("iteration", "simulations", "best", "iteration_best", "n_diverged", "wall_s")


def gene_box(cfg: Config):
    """(lo, hi) of the genes (levels), shape (n + 5,) (see the module docstring)."""
    n = len(cfg.plant.m_dry)
    d = n + 5
    code = GA.coding(cfg.ga, n)
    if not isinstance(code, GA.Layout):
        lo = np.ones(d)
        lo[1] = 2.0
        return lo, np.full(d, 2.0**cfg.ga.bits - 1)
    lo, hi = np.ones(d), np.empty(d)
    for i, (name, width, r) in enumerate(zip(code.names, code.bits, code.ranges)):
        hi[i] = 2.0**width - 1
        floor = 1.0 if name == "K2" else 0.0
        if r is None:
            lo[i] = 2.0 if name == "K2" else 1.0
            continue
        values = GA.gene_value(
            np.arange(2**width, dtype=np.float64), r, width, name.startswith("gamma"), code.gamma_scale
        )
        ok = np.flatnonzero(values > floor)
        if ok.size == 0:
            raise ConfigError(
                f"ga.genes.{name}: no level of the range meets the design condition {name} > {floor:g}"
            )
        lo[i] = float(ok[0])
    return lo, hi


def told_values(fitness) -> np.ndarray:
    """log fitness, a non-finite one replaced by log(2·|worst finite| + 1) (1 if none is finite)."""
    f = np.asarray(fitness, np.float64)
    finite = np.isfinite(f)
    worst = f[finite].max() if finite.any() else 1.0
    return np.log(np.where(finite, f, 2.0 * abs(worst) + 1.0))


class GeneStrategy:
    """Base of the strategies whose candidates are float gene levels (m, n + 5)."""

    history_columns = HISTORY_COLUMNS
    program, precompile = "metrics", False
    iteration_column = "iteration"

    def __init__(self, cfg: Config):
        self.cfg = cfg
        self.lo, self.hi = gene_box(cfg)
        self.popsize = cfg.ga.population

    def genes(self, candidates) -> np.ndarray:
        return np.asarray(candidates, np.float64)

    def gains(self, candidates):
        return GA.genes_to_gains(self.genes(candidates), self.cfg.ga)

    def best_fields(self, candidate) -> dict[str, Any]:
        return {"genes": [float(v) for v in candidate]}

    @property
    def batch(self) -> int:
        """Candidates an iteration may need simulated: its whole population."""
        return self.popsize


class RandomState(NamedTuple):
    rng: np.ndarray  # (6,) uint64
    iteration: np.ndarray  # () int64


class RandomSearch(GeneStrategy):
    """Uniform integer levels in the box (the GA's initial distribution), ``ga.population`` per ask."""

    name = "random"

    def init(self, seed: int) -> RandomState:
        return RandomState(seeded(seed), np.int64(0))

    def ask(self, state: RandomState):
        rng = rng_from(state.rng)
        x = (
            rng.integers(self.lo.astype(int), self.hi.astype(int) + 1, size=(self.popsize, len(self.lo)))
            * 1.0
        )
        return x, state._replace(rng=rng_array(rng))

    def tell(self, state: RandomState, candidates, fitness, results=None) -> RandomState:
        return state._replace(iteration=np.int64(int(state.iteration) + 1))


class CMAState(NamedTuple):
    rng: np.ndarray  # (6,) uint64
    iteration: np.ndarray  # () int64: generations told
    mean: np.ndarray  # (d,)
    sigma: np.ndarray  # ()
    cov: np.ndarray  # (d, d)
    p_sigma: np.ndarray  # (d,)
    p_c: np.ndarray  # (d,)
    x: np.ndarray  # (λ, d): the last ask's points (before clipping)


class CMAES(GeneStrategy):
    """CMA-ES with the tutorial's default parameters (module docstring)."""

    name = "cmaes"

    def __init__(self, cfg: Config, sigma0: float = CMAES_SIGMA0):
        super().__init__(cfg)
        d, lam = len(self.lo), self.popsize
        if lam < 2:
            raise ConfigError(f"ga.population: CMA-ES needs at least 2 candidates per iteration (got {lam})")
        self.sigma0 = sigma0
        mu = lam // 2
        w = np.log((lam + 1) / 2) - np.log(np.arange(1, lam + 1))  # tutorial eq. 49: all λ ranks
        pos, neg = w[:mu], w[mu:]
        self.mu_eff = pos.sum() ** 2 / np.sum(pos**2)
        me = self.mu_eff
        self.c_sigma = (me + 2) / (d + me + 5)
        self.d_sigma = 1 + 2 * max(0.0, np.sqrt((me - 1) / (d + 1)) - 1) + self.c_sigma
        self.c_c = (4 + me / d) / (d + 4 + 2 * me / d)
        self.c_1 = 2 / ((d + 1.3) ** 2 + me)
        self.c_mu = min(1 - self.c_1, 2 * (me - 2 + 1 / me) / ((d + 2) ** 2 + me))
        # active CMA (tutorial eqs. 50-53): the worse half gets negative weights in the covariance update
        neg = neg[neg < 0]
        me_neg = neg.sum() ** 2 / np.sum(neg**2) if neg.size else 0.0
        bounds = [1 + 2 * me_neg / (me + 2)]
        if self.c_mu > 0:  # c_mu = 0 (a population of 2): those bounds are +inf, the rank-mu update off
            bounds += [1 + self.c_1 / self.c_mu, (1 - self.c_1 - self.c_mu) / (d * self.c_mu)]
        scale = min(bounds)
        self.weights = np.concatenate([pos / pos.sum(), scale * w[mu:] / max(abs(neg.sum()), 1e-300)])
        self.mu = mu
        self.chi_d = np.sqrt(d) * (1 - 1 / (4 * d) + 1 / (21 * d * d))

    def init(self, seed: int) -> CMAState:
        rng = np.random.default_rng(seed)
        d = len(self.lo)
        mean = rng.uniform(0.0, 1.0, d)
        return CMAState(
            rng_array(rng),
            np.int64(0),
            mean,
            np.float64(self.sigma0),
            np.eye(d),
            np.zeros(d),
            np.zeros(d),
            np.zeros((0, d)),
        )

    @staticmethod
    def _eig(cov):
        vals, vecs = np.linalg.eigh(0.5 * (cov + cov.T))
        return vecs, np.sqrt(np.maximum(vals, 1e-300))

    def ask(self, state: CMAState):
        rng = rng_from(state.rng)
        B, D = self._eig(state.cov)
        z = rng.standard_normal((self.popsize, len(self.lo)))
        x = state.mean + state.sigma * (z * D) @ B.T
        return self.lo + (self.hi - self.lo) * np.clip(x, 0.0, 1.0), state._replace(rng=rng_array(rng), x=x)

    def tell(self, state: CMAState, candidates, fitness, results=None) -> CMAState:
        d = len(self.lo)
        outside = np.sum((state.x - np.clip(state.x, 0.0, 1.0)) ** 2, axis=1)
        order = np.argsort(told_values(fitness) + outside, kind="stable")
        y = (state.x[order] - state.mean) / state.sigma  # ranked, best first
        w = self.weights
        y_w = w[: self.mu] @ y[: self.mu]
        mean = state.mean + state.sigma * y_w
        B, D = self._eig(state.cov)
        inv_sqrt = lambda v: (v @ B) / D @ B.T  # noqa: E731  (C^{-1/2} v, row-wise)
        cs, cc, me = self.c_sigma, self.c_c, self.mu_eff
        p_sigma = (1 - cs) * state.p_sigma + np.sqrt(cs * (2 - cs) * me) * inv_sqrt(y_w)
        g = int(state.iteration) + 1
        norm = np.linalg.norm(p_sigma)
        h_sigma = float(norm / np.sqrt(1 - (1 - cs) ** (2 * g)) < (1.4 + 2 / (d + 1)) * self.chi_d)
        p_c = (1 - cc) * state.p_c + h_sigma * np.sqrt(cc * (2 - cc) * me) * y_w
        w_o = w.copy()  # negative weights rescaled by d / ‖C^{-1/2} y‖² (tutorial eq. 46)
        neg = w < 0
        w_o[neg] *= d / np.maximum(np.sum(inv_sqrt(y[neg]) ** 2, axis=1), 1e-300)
        rank_mu = (y * w_o[:, None]).T @ y
        delta = (1 - h_sigma) * cc * (2 - cc)
        cov = (
            (1 + self.c_1 * delta - self.c_1 - self.c_mu * w.sum()) * state.cov
            + self.c_1 * np.outer(p_c, p_c)
            + self.c_mu * rank_mu
        )
        sigma = state.sigma * np.exp((cs / self.d_sigma) * (norm / self.chi_d - 1))
        return state._replace(
            iteration=np.int64(g),
            mean=mean,
            sigma=np.float64(sigma),
            cov=0.5 * (cov + cov.T),
            p_sigma=p_sigma,
            p_c=p_c,
        )

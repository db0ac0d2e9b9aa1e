"""The classical Gray-coded genetic algorithm of the paper (§4–5, docs/MODEL.md §5): host-side NumPy.

A chromosome is a ``uint8`` bit array of length 7·bits (63 for 9 bits): the Gray codes of the seven
integer genes (GK1, GK2, Gψ, Gγ1, Gγ2, Gμ, GB), most significant bit first. For an n-link arm there
is one γ per link, so n + 5 genes (:func:`n_genes`): (GK1, GK2, Gψ, Gγ1 … Gγn, Gμ, GB). All randomness comes
from an explicit ``numpy.random.Generator``; nothing here touches JAX.

Operators (each a small pure function of ``rng`` and arrays):

* :func:`random_valid` — uniform integers in [0, 2^bits − 1], Gray-encoded; invalid ones redrawn.
* :func:`tournament` — ``k`` distinct members drawn at random; the lowest fitness wins.
* :func:`crossover` — 3 distinct cut points split the string into 4 parts; the children swap the
  1st and 3rd parts. Invalid children are replaced by random valid chromosomes.
* :func:`mutate` — with probability p, flip one random bit; an invalid result is retried.
* :func:`next_population` — elite first, then selection + crossover until full, then mutation.

Design conditions (eq. 55) as the validity test: K1 > 0, K2 > 1, ψ > 0, μ > 0, B > 0, γ_j > 0.
Eq. 55's condition on B, λ_min(B M_c⁻¹ − (1 + ½‖B M_c⁻¹‖²) I) > 0, can never hold, since
x − 1 − x²/2 < 0 for every real x; it is documented here and not checked.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from jaxuw.config.params import Gains, gain_names
from jaxuw.config.settings import GASettings, GeneRange

N_GENES = 7  # the paper's 2-link arm
MAX_RETRIES = 10_000


def n_genes(n_links: int) -> int:
    """Genes per chromosome: K1, K2, ψ, γ_1 … γ_n, μ, B."""
    return n_links + 5


class Layout(NamedTuple):
    """The chromosome when ``ga.genes`` sets per-gain ranges: each gene's name, width in bits and
    range (``None``: the paper's box, v as is, γ = v · gamma_scale). Without ranges the coding is the
    plain integer ``ga.bits`` and every function below takes its original, paper path."""

    names: tuple[str, ...]
    bits: tuple[int, ...]
    ranges: tuple[GeneRange | None, ...]
    gamma_scale: float


Coding = int | Layout


def coding(ga: GASettings, n_links: int) -> Coding:
    """``ga.bits`` (the paper's chromosome) or a :class:`Layout` when ``ga.genes`` is set."""
    if not ga.genes:
        return ga.bits
    names = gain_names(n_links)
    ranges = tuple(ga.genes.get(k) for k in names)
    bits = tuple(r.bits if r is not None and r.bits is not None else ga.bits for r in ranges)
    return Layout(names, bits, ranges, ga.gamma_scale)


def gene_widths(c: Coding, n_links: int) -> tuple[int, ...]:
    """Each gene's width in bits."""
    return c.bits if isinstance(c, Layout) else (c,) * n_genes(n_links)


def chromosome_length(c: Coding, n_links: int) -> int:
    return sum(gene_widths(c, n_links))


def gene_value(v, r: GeneRange | None, width: int, is_gamma: bool, gamma_scale: float):
    """Level(s) v of one gene ↦ its gain value: the paper's box (v, or v · gamma_scale for γ) or ``r``'s range."""
    if r is None:
        return v * gamma_scale if is_gamma else v * 1.0
    frac = v / (2.0**width - 1)
    if r.scale == "log":
        return r.low * (r.high / r.low) ** frac
    return r.low + frac * (r.high - r.low)


def layout_values(levels, lay: Layout, xp=np):
    """Gene levels (..., d) ↦ gain values (..., d) under ``lay`` (NumPy, or ``xp = jax.numpy``)."""
    cols = [
        gene_value(levels[..., i], r, w, name.startswith("gamma"), lay.gamma_scale)
        for i, (name, w, r) in enumerate(zip(lay.names, lay.bits, lay.ranges))
    ]
    return xp.stack(cols, axis=-1)


def _valid_values(val) -> np.ndarray:
    """The design conditions on gain values (..., d): K1, ψ, γ, μ, B > 0 and K2 > 1."""
    return np.all(val > 0, axis=-1) & (val[..., 1] > 1)


# ------------------------------------------------------------------------------------ coding
def gray_encode(v):
    """Binary-reflected Gray code g = v XOR (v >> 1) (elementwise on integers)."""
    v = np.asarray(v, dtype=np.int64)
    return v ^ (v >> 1)


def gray_decode(g):
    """Inverse of :func:`gray_encode`: v = g XOR (g >> 1) XOR (g >> 2) XOR …"""
    v = np.asarray(g, dtype=np.int64).copy()
    shift = v >> 1
    while np.any(shift):
        v ^= shift
        shift >>= 1
    return v


def encode(genes, bits: Coding) -> np.ndarray:
    """Integer genes (..., 7) → chromosome bits (..., 7·bits), Gray-coded, MSB first (per-gene widths
    under a :class:`Layout`)."""
    if isinstance(bits, Layout):
        genes = np.asarray(genes)
        return np.concatenate([encode(genes[..., i : i + 1], w) for i, w in enumerate(bits.bits)], axis=-1)
    g = gray_encode(genes)
    powers = np.arange(bits - 1, -1, -1)
    return ((g[..., None] >> powers) & 1).astype(np.uint8).reshape(*g.shape[:-1], -1)


def decode(chrom, bits: Coding) -> np.ndarray:
    """Chromosome bits (..., 7·bits) → integer genes (..., 7) (per-gene widths under a :class:`Layout`)."""
    if isinstance(bits, Layout):
        chrom = np.asarray(chrom)
        edges = np.cumsum((0,) + bits.bits)
        return np.concatenate(
            [decode(chrom[..., lo:hi], hi - lo) for lo, hi in zip(edges[:-1], edges[1:])], axis=-1
        )
    c = np.asarray(chrom, dtype=np.int64).reshape(*np.shape(chrom)[:-1], -1, bits)
    g = (c << np.arange(bits - 1, -1, -1)).sum(axis=-1)
    return gray_decode(g)


def chromosomes_to_gains(chroms, ga: GASettings, n_links: int) -> Gains:
    """Chromosomes (m, L) → the batch of gains they code (:func:`decode`, then :func:`genes_to_gains`)."""
    return genes_to_gains(decode(chroms, coding(ga, n_links)), ga)


def genes_to_gains(genes, ga: GASettings, xp=np) -> Gains:
    """K1, K2, ψ, μ, B = v; γ_j = v · gamma_scale (docs/MODEL.md §5); a gain with a ``ga.genes``
    range takes its level's value in that range. Leaves are float64 arrays (NumPy; with
    ``xp = jax.numpy`` traceable, for continuous levels under a gradient)."""
    v = np.asarray(genes, dtype=np.float64) if xp is np else genes
    if ga.genes:  # values through each gain's range (γ without a range: v · gamma_scale, inside)
        return Gains.from_vector(layout_values(v, coding(ga, v.shape[-1] - 5), xp))
    g = Gains.from_vector(v)
    return g._replace(gamma=g.gamma * ga.gamma_scale)


def is_valid_genes(genes) -> np.ndarray:
    """Design conditions on integer genes: K1, ψ, γ, μ, B > 0 and K2 > 1."""
    v = np.asarray(genes)
    return np.all(v >= 1, axis=-1) & (v[..., 1] > 1)


def design_violations(gains: Gains) -> list:
    """The design conditions (eq. 55, as checkable) that ``gains`` violates, as text: K1 > 0, K2 > 1,
    ψ > 0, γ_j > 0, μ > 0, B > 0. Eq. 55's B condition can never hold and is not checked (docs/MODEL.md §5)."""
    out = []
    for name, value, low in (
        ("K1", gains.K1, 0.0),
        ("K2", gains.K2, 1.0),
        ("psi", gains.psi, 0.0),
        ("mu", gains.mu, 0.0),
        ("B", gains.B, 0.0),
    ):
        if not float(value) > low:
            out.append(f"{name} > {low:g} (got {float(value):g})")
    for j, g in enumerate(np.atleast_1d(np.asarray(gains.gamma, float))):
        if not g > 0:
            out.append(f"gamma{j + 1} > 0 (got {g:g})")
    return out


def is_valid(chrom, bits: Coding) -> np.ndarray:
    if isinstance(bits, Layout):  # the design conditions on the decoded values
        return _valid_values(layout_values(decode(chrom, bits).astype(np.float64), bits))
    return is_valid_genes(decode(chrom, bits))


def to_bitstring(chrom) -> str:
    return "".join(str(int(b)) for b in np.asarray(chrom).ravel())


def from_bitstring(s: str) -> np.ndarray:
    return np.frombuffer(s.encode(), dtype=np.uint8) - ord("0")


# ------------------------------------------------------------------------------------ operators
def random_valid(rng: np.random.Generator, n: int, bits: Coding, genes_per: int = N_GENES) -> np.ndarray:
    """n random valid chromosomes: uniform genes in [0, 2^bits − 1], invalid ones redrawn."""
    if isinstance(bits, Layout):
        top = 2 ** np.asarray(bits.bits, dtype=np.int64)
        out = np.empty((n, sum(bits.bits)), dtype=np.uint8)
        for i in range(n):
            for _ in range(MAX_RETRIES):
                levels = rng.integers(0, top)
                if _valid_values(layout_values(levels.astype(np.float64), bits)):
                    break
            else:
                raise ValueError(
                    "ga.genes: no valid chromosome found: check the ranges against the design "
                    "conditions (K2 > 1, the others > 0)"
                )
            out[i] = encode(levels, bits)
        return out
    out = np.empty((n, genes_per * bits), dtype=np.uint8)
    for i in range(n):
        for _ in range(MAX_RETRIES):
            genes = rng.integers(0, 2**bits, size=genes_per)
            if is_valid_genes(genes):
                break
        out[i] = encode(genes, bits)
    return out


def tournament(rng: np.random.Generator, fitness, k: int) -> int:
    """Index of the lowest-fitness member among k distinct members drawn at random."""
    members = rng.choice(len(fitness), size=k, replace=False)
    return int(members[np.argmin(np.asarray(fitness)[members])])


def cut_points(rng: np.random.Generator, length: int) -> np.ndarray:
    """3 distinct sorted cut points in 1..length−1, splitting a string into 4 non-empty parts."""
    return np.sort(rng.choice(np.arange(1, length), size=3, replace=False))


def crossover_at(a, b, cuts) -> tuple[np.ndarray, np.ndarray]:
    """Swap parts 1 and 3 (bits [0, c1) and [c2, c3)) between parents a and b."""
    c1, c2, c3 = cuts
    x, y = np.array(a, copy=True), np.array(b, copy=True)
    for lo, hi in ((0, c1), (c2, c3)):
        x[lo:hi], y[lo:hi] = b[lo:hi], a[lo:hi]
    return x, y


def crossover(rng: np.random.Generator, a, b, bits: int, cuts=None):
    """Three-cut-point crossover; a child violating the design conditions is replaced.

    ``cuts`` fixes the cut points (default: drawn by :func:`cut_points`).
    """
    x, y = crossover_at(a, b, cut_points(rng, len(a)) if cuts is None else cuts)
    per = None if isinstance(bits, Layout) else len(a) // bits
    return tuple(c if is_valid(c, bits) else random_valid(rng, 1, bits, per)[0] for c in (x, y))


def mutate(rng: np.random.Generator, chrom, p: float, bits: Coding) -> np.ndarray:
    """With probability p flip exactly one random bit; an invalid result is retried (another bit)."""
    if rng.random() >= p:
        return np.array(chrom, copy=True)
    for _ in range(MAX_RETRIES):
        out = np.array(chrom, copy=True)
        i = rng.integers(len(out))
        out[i] ^= 1
        if is_valid(out, bits):
            return out
    return np.array(chrom, copy=True)  # pragma: no cover  (no valid one-bit neighbour)


def next_population(
    rng: np.random.Generator, population, fitness, elite, ga: GASettings, code: Coding | None = None
) -> np.ndarray:
    """One GA generation: [elite] + children of tournament-selected parents, then mutation.

    The elite (best chromosome so far) is carried unchanged and not mutated. Children are added in
    pairs until the population is full (the second child is dropped if only one slot is left).
    ``code`` is the chromosome's :func:`coding` (default ``ga.bits``, the paper's).
    """
    bits = ga.bits if code is None else code
    P = ga.population
    new = [np.array(elite, copy=True)] if ga.elitism else []
    while len(new) < P:
        a = population[tournament(rng, fitness, ga.tournament)]
        b = population[tournament(rng, fitness, ga.tournament)]
        if rng.random() < ga.crossover:
            kids = crossover(rng, a, b, bits)
        else:
            kids = (np.array(a, copy=True), np.array(b, copy=True))
        new.extend(kids[: P - len(new)])
    n_keep = 1 if ga.elitism else 0
    out = np.stack(new)
    for i in range(n_keep, P):
        out[i] = mutate(rng, out[i], ga.mutation, bits)
    return out

"""Settings of a tuning run: the genetic algorithm, the per-gain search ranges and how the population
evaluator spreads a batch over the machine (config sections ``[ga]``, ``[ga.genes.NAME]``,
``[evaluator]``). Frozen dataclasses, validated once by :func:`jaxuw.config.validate`."""

from __future__ import annotations

import dataclasses

from jaxuw.config.schema import param


@dataclasses.dataclass(frozen=True)
class GeneRange:
    """The search range of one gain (``[ga.genes.NAME]``): 2^bits levels from ``low`` to ``high``
    inclusive, spaced evenly (``scale = "linear"``) or geometrically (``"log"``, needs low > 0);
    ``bits = None`` takes ``ga.bits``. Level v ↦ low + v (high − low)/(2^bits − 1), or
    low (high/low)^{v/(2^bits − 1)}."""

    low: float = param(
        unit="gain's unit",
        allowed="finite, low < high",
        doc="lowest value of the gain NAME's search range (inclusive)",
    )
    high: float = param(
        unit="gain's unit", allowed="finite, low < high", doc="highest value of the range (inclusive)"
    )
    scale: str = param(
        "linear",
        choices=("linear", "log"),
        doc="`linear` (evenly spaced levels) or `log` (geometric; needs low > 0)",
    )
    bits: int | None = param(
        None,
        doc="bits of this gene (2^bits levels); absent: `ga.bits`",
        check=lambda v: 1 <= v <= 30,
        allowed="an integer in [1, 30]",
    )


@dataclasses.dataclass(frozen=True)
class EvaluatorSettings:
    """How the population evaluator (:class:`jaxuw.sim.evaluator.PopulationEvaluator`) spreads a batch
    over the machine (config section ``[evaluator]``). None of these fields changes a number: only
    the time a batch takes.

    devices         how many local devices share a population's evaluation (the population axis is
                    sharded over them); 0 = all. ``jaxuw`` on the CLI exposes every CPU core as a host
                    device; in your own process, call ``jaxuw.run.xla_setup.configure(2)`` (two devices and
                    the CLI's one kernel per loop) before JAX starts to get two.
    adaptive_batch  evaluate a GA generation's few new chromosomes on a smaller compiled batch
                    instead of padding the full one [decision: on by default, it saves ~40 % of a paper
                    GA]; ``call_sizes`` says which sizes. ``false``: one program of the whole population.
    call_sizes      the compiled batch sizes under ``adaptive_batch``. ``"split"``: 2, 3 and 4 chromosomes
                    per device, a larger batch split into several calls (the fewest padded slots, plus one
                    slot's cost per call): on a CPU a call costs in proportion to its batch from 2 per
                    device on (one kernel per loop), so larger programs buy nothing and padding a
                    generation of 5 to 8 wastes 3 of 8 slots (docs/performance.md).
                    ``"powers"``: one call of the smallest devices·2^k that holds the batch (right where
                    a call's cost hardly grows with its batch, as on an accelerator). ``"auto"``
                    (default): ``"split"`` on CPU devices, else ``"powers"``.
                    On the fused kernel's path every size gives a chromosome the same fitness bits
                    (tested), so the choice changes the time only (the generic step: within ≈ 1e-10).
    cache_max_mb    the size limit of the compile cache's folder in MB, least recently used entries evicted
                    first (:mod:`jaxuw.run.compile_cache`); 0 (default): ``$JAXUW_CACHE_MAX_MB``, else 2048.
    """

    devices: int = param(
        0,
        doc="local devices a population is sharded over; 0: all",
        check=lambda v: v >= 0,
        allowed="an integer >= 0 (0: all local devices)",
    )
    adaptive_batch: bool = param(
        True, doc="evaluate a generation's few new chromosomes on a smaller compiled batch"
    )
    call_sizes: str = param(
        "auto",
        doc="compiled batch sizes: `split` (2, 3, 4 per device), `powers` (devices · 2^k) or `auto`",
        choices=("auto", "split", "powers"),
    )
    cache_max_mb: float = param(
        0.0,
        unit="MB",
        doc="size limit of the compile cache's folder (LRU); 0: `$JAXUW_CACHE_MAX_MB`, else 2048",
        check=lambda v: v >= 0,
        allowed=">= 0 MB (0: $JAXUW_CACHE_MAX_MB, else 2048)",
    )


@dataclasses.dataclass(frozen=True)
class GASettings:
    """The Gray-coded genetic algorithm (docs/MODEL.md §5, paper §4–5).

    population   chromosomes per generation (16)
    generations  evaluated populations, the first being the random one (50)
    mutation     per-chromosome probability of flipping one random bit (0.25)
    crossover    probability that a selected pair is crossed (1.0: the paper always crosses)
    tournament   members drawn (without replacement) for each of the two tournaments (3)
    bits         bits per gene (9): integer genes v ∈ [0, 2^bits − 1]
    gamma_scale  γ_j = v · gamma_scale (1/512 [decision: the printed 1/513 misses γ1 = 0.5625])
    elitism      carry the best chromosome so far unchanged into every new population
    seed         seeds the host ``numpy.random.Generator``: one seed fixes the whole run
    genes        per-gain search ranges, ``{name: GeneRange}`` (``[ga.genes.K1]`` tables); gains not
                 listed keep the paper's box (integer v, γ = v · gamma_scale). Empty (default): the
                 paper's chromosome, bit for bit.
    """

    population: int = param(
        16,
        doc="chromosomes per generation",
        check=lambda v: 2 <= v <= 1_000_000,
        allowed="an integer in [2, 1000000]",
    )
    generations: int = param(
        50,
        doc="evaluated populations, the first being the random one",
        check=lambda v: v >= 1,
        allowed="an integer >= 1",
    )
    mutation: float = param(
        0.25,
        doc="per-chromosome probability of flipping one random bit",
        check=lambda v: 0 <= v <= 1,
        allowed="a probability in [0, 1]",
    )
    crossover: float = param(
        1.0,
        doc="probability that a selected pair is crossed (the paper always crosses)",
        check=lambda v: 0 <= v <= 1,
        allowed="a probability in [0, 1]",
    )
    tournament: int = param(
        3,
        doc="members drawn without replacement for each of the two tournaments",
        check=lambda v: v >= 1,
        allowed="an integer >= 1",
    )
    bits: int = param(
        9,
        doc="bits per gene: integer genes v ∈ [0, 2^bits − 1]",
        check=lambda v: 2 <= v <= 30,
        allowed="an integer in [2, 30]",
    )
    gamma_scale: float = param(
        1.0 / 512.0, doc="γ_j = v · gamma_scale (1/512)", check=lambda v: v > 0, allowed="> 0"
    )
    elitism: bool = param(True, doc="carry the best chromosome so far unchanged into every new population")
    seed: int = param(
        0,
        doc="seed of the GA's random generator: one seed fixes the whole run",
        check=lambda v: v >= 0,
        allowed="an integer >= 0",
    )
    genes: dict[str, GeneRange] = param(factory=dict, key=False)

"""The GA operators (docs/MODEL.md §5)."""

import numpy as np

from jaxuw.config.settings import GASettings
from jaxuw.opt import ga as GA

BITS = 9


def test_gray_round_trip_and_one_bit_steps():
    v = np.arange(512)
    g = GA.gray_encode(v)
    assert np.array_equal(GA.gray_decode(g), v)
    assert len(np.unique(g)) == 512 and g.max() == 511
    diff = g[1:] ^ g[:-1]
    assert all(bin(int(d)).count("1") == 1 for d in diff)


def test_chromosome_encode_decode_round_trip(rng):
    genes = rng.integers(0, 512, size=(100, 7))
    chrom = GA.encode(genes, BITS)
    assert chrom.shape == (100, 63) and set(np.unique(chrom)) <= {0, 1}
    assert np.array_equal(GA.decode(chrom, BITS), genes)
    s = GA.to_bitstring(chrom[0])
    assert len(s) == 63 and np.array_equal(GA.from_bitstring(s), chrom[0])


def test_decoding_to_gains():
    gains = GA.genes_to_gains(np.array([1, 19, 470, 288, 29, 47, 27]), GASettings())
    assert (gains.K1, gains.K2, gains.psi, gains.mu, gains.B) == (1, 19, 470, 47, 27)
    assert gains.gamma[0] == 0.5625  # the paper's γ1 = 288/512 (docs/MODEL.md decision: /512, not /513)


def test_design_conditions():
    ok = np.array([1, 2, 1, 1, 1, 1, 1])
    assert GA.is_valid_genes(ok)
    for j in range(7):
        bad = ok.copy()
        bad[j] = 0
        assert not GA.is_valid_genes(bad)
    assert not GA.is_valid_genes(np.array([1, 1, 1, 1, 1, 1, 1]))  # K2 > 1


def test_random_valid(rng):
    pop = GA.random_valid(rng, 200, BITS)
    assert GA.is_valid(pop, BITS).all()
    assert len(np.unique(pop, axis=0)) == 200


def test_crossover_swaps_exactly_parts_one_and_three(rng):
    for _ in range(50):
        a, b = GA.random_valid(rng, 2, BITS)
        cuts = GA.cut_points(rng, 63)
        assert len(set(cuts)) == 3 and 1 <= cuts[0] and cuts[2] <= 62
        x, y = GA.crossover_at(a, b, cuts)
        c1, c2, c3 = cuts
        for lo, hi, from_x, from_y in ((0, c1, b, a), (c1, c2, a, b), (c2, c3, b, a), (c3, 63, a, b)):
            assert np.array_equal(x[lo:hi], from_x[lo:hi]) and np.array_equal(y[lo:hi], from_y[lo:hi])


def test_invalid_children_are_replaced_by_valid_ones(rng):
    a = GA.encode(np.array([511, 5, 5, 5, 5, 5, 5]), BITS)  # K1 gray code 100000000
    b = GA.encode(np.array([1, 5, 5, 5, 5, 5, 5]), BITS)  # K1 gray code 000000001
    raw_x, raw_y = GA.crossover_at(a, b, (1, 30, 40))
    assert not GA.is_valid(raw_x, BITS) and GA.is_valid(raw_y, BITS)  # child x has K1 = 0
    x, y = GA.crossover(rng, a, b, BITS, cuts=(1, 30, 40))
    assert GA.is_valid(x, BITS) and not np.array_equal(x, raw_x)
    assert np.array_equal(y, raw_y)


def test_mutation_flips_exactly_one_bit(rng):
    pop = GA.random_valid(rng, 100, BITS)
    for c in pop:
        m = GA.mutate(rng, c, 1.0, BITS)
        assert int(np.sum(m != c)) == 1 and GA.is_valid(m, BITS)
        assert np.array_equal(GA.mutate(rng, c, 0.0, BITS), c)


def test_mutation_rate(rng):
    pop = GA.random_valid(rng, 2000, BITS)
    changed = np.mean([np.any(GA.mutate(rng, c, 0.25, BITS) != c) for c in pop])
    assert 0.22 < changed < 0.28


def test_tournament_win_frequencies_are_those_of_k_distinct_members():
    """A k-tournament of n distinct members picks the r-th best with probability C(n − r, k − 1)/C(n, k)
    (best first): 10/20, 6/20, 3/20, 1/20, 0, 0 for n = 6, k = 3 — so the two worst never win and a
    diverged (inf) member only wins against other infs."""
    from math import comb

    fit = np.array([5.0, 1.0, np.inf, 3.0, 0.5, 2.0])
    order = np.argsort(fit)  # best first: 4, 1, 5, 3, 0, 2
    rng = np.random.default_rng(0)
    wins = np.bincount([GA.tournament(rng, fit, 3) for _ in range(20_000)], minlength=6) / 20_000
    expected = np.array([comb(6 - r, 2) / comb(6, 3) for r in range(1, 7)])
    np.testing.assert_allclose(wins[order], expected, atol=0.015)
    assert wins[order[-2:]].sum() == 0
    assert GA.tournament(np.random.default_rng(0), fit, 6) == 4  # everyone in: the best
    assert GA.tournament(np.random.default_rng(0), np.full(4, np.inf), 2) in range(4)


def test_next_population_keeps_elite_and_validity(rng):
    ga = GASettings(population=16)
    pop = GA.random_valid(rng, 16, BITS)
    fit = rng.uniform(size=16)
    elite = pop[np.argmin(fit)]
    new = GA.next_population(rng, pop, fit, elite, ga)
    assert new.shape == (16, 63) and np.array_equal(new[0], elite)
    assert GA.is_valid(new, BITS).all()
    odd = GA.next_population(rng, pop[:5], fit[:5], pop[0], GASettings(population=5))
    assert odd.shape == (5, 63)

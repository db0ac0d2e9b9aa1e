"""Per-gain search ranges ([ga.genes.NAME]: low, high, linear/log, bits) for the GA and the other tuners."""

import json
import os

import numpy as np
import pytest

from jaxuw.config import ConfigError, from_dict
from jaxuw.opt import RandomSearch, gene_box
from jaxuw.opt import ga as GA
from tests.conftest import SMALL_ARGS, cli

RANGES = {
    "K1": {"low": 0.1, "high": 50.0, "scale": "log", "bits": 6},
    "K2": {"low": 0.0, "high": 30.0, "bits": 4},
    "gamma2": {"low": 0.01, "high": 1.0},
}


def test_levels_decode_to_the_range_linear_and_log():
    cfg = from_dict({"ga": {"genes": RANGES}})
    code = GA.coding(cfg.ga, 2)
    assert code.bits == (6, 4, 9, 9, 9, 9, 9) and GA.chromosome_length(code, 2) == 55
    levels = np.array(
        [[0, 0, 7, 288, 0, 47, 27], [63, 15, 7, 288, 511, 47, 27], [21, 5, 7, 288, 255, 47, 27]], float
    )
    g = GA.genes_to_gains(levels, cfg.ga)
    np.testing.assert_allclose(g.K1, [0.1, 50.0, 0.1 * 500 ** (21 / 63)], rtol=1e-14)  # geometric
    np.testing.assert_allclose(g.K2, [0.0, 30.0, 10.0], rtol=1e-14)  # linear, 2^4 levels inclusive
    np.testing.assert_allclose(g.gamma[:, 0], 288 / 512)  # no range: the paper's γ = v/512
    np.testing.assert_allclose(g.gamma[:, 1], [0.01, 1.0, 0.01 + 0.99 * 255 / 511], rtol=1e-14)
    np.testing.assert_array_equal(g.psi, 7.0)
    # encode ∘ decode is the identity with per-gene widths
    chrom = GA.encode(levels.astype(int), code)
    assert chrom.shape == (3, 55) and np.array_equal(GA.decode(chrom, code), levels)


def test_validity_is_checked_on_the_decoded_values():
    cfg = from_dict({"ga": {"genes": RANGES}})
    code = GA.coding(cfg.ga, 2)
    pop = GA.random_valid(np.random.default_rng(1), 200, code)
    g = GA.genes_to_gains(GA.decode(pop, code), cfg.ga)
    assert (g.K2 > 1).all() and (g.K1 >= 0.1).all() and (g.K1 <= 50).all()
    assert (GA.decode(pop, code)[:, 1] == 0).sum() == 0  # K2 level 0 is 0.0: invalid, never drawn
    lo, hi = gene_box(cfg)  # the other tuners' box, in levels: K2 from its first valid level (1 → 2.0)
    assert lo[1] == 1 and hi[1] == 15 and lo[0] == 0 and hi[0] == 63
    rs = RandomSearch(cfg)
    genes, _ = rs.ask(rs.init(0))
    assert (genes >= lo).all() and (genes <= hi).all()


@pytest.mark.slow
def test_ga_with_ranges_through_the_cli(tmp_path):
    toml = tmp_path / "ranges.toml"
    toml.write_text(
        '[ga.genes.K1]\nlow = 0.1\nhigh = 50.0\nscale = "log"\nbits = 6\n'
        "[ga.genes.K2]\nlow = 0.0\nhigh = 30.0\nbits = 4\n"
    )
    out = tmp_path / "run"
    r = cli(["tune", "--config", str(toml), *SMALL_ARGS, "--out", str(out)])
    assert r.returncode == 0, r.stderr
    best = json.loads((out / "best.json").read_text())
    assert len(best["chromosome"]) == 55
    k1_levels = 0.1 * 500 ** (np.arange(64) / 63)
    assert np.min(np.abs(k1_levels - best["gains"]["K1"])) < 1e-12 * best["gains"]["K1"]  # on the grid
    assert best["gains"]["K2"] > 1 and best["gains"]["K2"] in [30.0 * v / 15 for v in range(16)]
    pop = np.load(out / "population.npz")
    assert pop["chromosomes"].shape == (5, 6, 55)  # generations × population × bits
    assert "[ga.genes.K1]" in (out / "config.toml").read_text()
    r = cli(["tune", "--resume", str(out), "--no-progress"])  # the saved ranges round-trip
    assert r.returncode == 0 and "already complete" in r.stdout, r.stderr


@pytest.mark.parametrize(
    "text,needle",
    [
        ("[ga.genes.K1]\nlow = 5.0\nhigh = 1.0\n", "ga.genes.K1: must have low < high"),
        ('[ga.genes.K1]\nlow = 0.0\nhigh = 1.0\nscale = "log"\n', "ga.genes.K1.low: must be > 0 with scale"),
        (
            "[ga.genes.K1]\nlow = 1.0\nhigh = 2.0\nbits = 31\n",
            "ga.genes.K1.bits: must be an integer in [1, 30]",
        ),
        ("[ga.genes.kappa]\nlow = 1.0\nhigh = 2.0\n", "unknown key 'ga.genes.kappa'"),
    ],
)
def test_bad_ranges_are_one_line(tmp_path, text, needle):
    toml = tmp_path / "bad.toml"
    toml.write_text(text)
    r = cli(["tune", "--config", str(toml), "--out", str(tmp_path / "run")])
    assert r.returncode == 2 and needle in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not os.path.exists(tmp_path / "run")
    with pytest.raises(ConfigError):
        from_dict({"ga": {"genes": {"K1": {"low": 1.0, "high": 1.0}}}})

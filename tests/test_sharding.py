"""The population axis sharded over 2 host devices gives the single-device results."""

import numpy as np
import pytest

from jaxuw.config import from_dict
from jaxuw.opt import ga as GA
from jaxuw.sim.evaluator import PopulationEvaluator
from tests.conftest import SMALL_CONFIG, cli


def _evaluator(devices, batch):
    """The canonical problem's evaluator (one compiled batch size) on ``devices`` devices."""
    return PopulationEvaluator(
        from_dict({**SMALL_CONFIG, "evaluator": {**SMALL_CONFIG["evaluator"], "devices": devices}}), batch
    )


@pytest.mark.slow
def test_sharded_equals_single_device_with_odd_population(rng):
    chrom = GA.random_valid(rng, 7, 9)
    one, two = _evaluator(1, 7), _evaluator(2, 7)
    assert (one.batch, two.batch) == (8, 8)  # padded to the devices × a power of two (>= 2)
    gains = GA.chromosomes_to_gains(chrom, one.cfg.ga, 2)
    a, b = one(gains), two(gains)
    assert a["fitness"].shape == b["fitness"].shape == (7,)
    for k in a:
        # not bitwise: XLA compiles the per-device shape differently (observed ≤ 3e-8 relative)
        np.testing.assert_allclose(a[k], b[k], rtol=1e-6, equal_nan=True)


# (whole runs on 1 vs 2 devices, and 2 processes, are compared in test_distributed.py)


def test_too_many_devices_is_a_config_error(tmp_path):
    r = cli(["tune", "--devices", "64", "--out", str(tmp_path / "run")], cwd=tmp_path)
    assert r.returncode == 2 and "evaluator.devices" in r.stderr
    assert list(tmp_path.iterdir()) == []

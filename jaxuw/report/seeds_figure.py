"""The figure of a many-seed GA run (``jaxuw tune --seeds``): best fitness so far per seed and where each
seed's best gains lie in their search range."""

from __future__ import annotations

import numpy as np

from jaxuw.config.params import gain_names
from jaxuw.opt import ga as GA


def write_seeds_figure(res) -> list[str]:
    """Write ``DIR/seeds.png`` and ``.pdf`` for a :class:`~jaxuw.opt.seeds.SeedsResult` whose ``out`` is
    DIR (left: best fitness so far per seed; right: each gain's position in its search range, one dot
    per seed); returns the paths. Skipped, with an empty list, without matplotlib or an ``out``."""
    try:
        from jaxuw.report import plotting
    except ImportError:
        return []
    if res.out is None:
        return []
    cfg = res.results[0].config
    n = len(cfg.plant.m_dry)
    code = GA.coding(cfg.ga, n)
    names = gain_names(n)
    top = 2.0 ** np.asarray(GA.gene_widths(code, n)) - 1
    pos = np.array([GA.decode(GA.from_bitstring(r.best_chromosome), code) / top for r in res.results])
    curves = {s: [h["best"] for h in r.history] for s, r in zip(res.seeds, res.results)}
    return plotting.seeds_spread(curves, names, pos, res.out)

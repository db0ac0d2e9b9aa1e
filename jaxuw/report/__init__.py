"""Comparisons and figures: the paper's comparison table and plots (:mod:`~jaxuw.report.compare`),
the matplotlib figures (:mod:`~jaxuw.report.plotting`, on an Agg canvas, pyplot untouched)."""

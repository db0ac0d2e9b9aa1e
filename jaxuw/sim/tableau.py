r"""Butcher tableaux of the fixed-step explicit Runge–Kutta integrators (``sim.integrator``).

An s-stage explicit method advances x' = f(t, x) by

.. math:: k_i = f\Big(t + c_i h,\; x + h \sum_{j<i} a_{ij} k_j\Big), \qquad
          x^+ = x + h \sum_i b_i k_i .

``"rk4"`` is the classical method (order 4, 4 stages); ``"dp5"`` the 5th-order solution of the
Dormand–Prince 5(4) pair (6 stages; its 7th, FSAL stage only serves the embedded error estimate,
which a fixed step does not use). Both are used by the generic step
(:func:`jaxuw.sim.rollout.explicit_rk_step`) and by the fused 2-link kernel (:mod:`jaxuw.sim.kernel`).
"""

from __future__ import annotations

from typing import NamedTuple, Tuple


class Tableau(NamedTuple):
    """Coefficients of an explicit method: ``a`` strictly lower triangular (rows of length s),
    weights ``b``, nodes ``c``, and the classical ``order``."""

    a: Tuple[Tuple[float, ...], ...]
    b: Tuple[float, ...]
    c: Tuple[float, ...]
    order: int

    @property
    def stages(self) -> int:
        return len(self.b)


RK4 = Tableau(a=((0.0, 0.0, 0.0, 0.0), (0.5, 0.0, 0.0, 0.0), (0.0, 0.5, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0)),
              b=(1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0), c=(0.0, 0.5, 0.5, 1.0), order=4)

#: Dormand & Prince (1980), "A family of embedded Runge–Kutta formulae", the 5th-order weights.
DP5 = Tableau(
    a=((0.0,) * 6,
       (1 / 5, 0.0, 0.0, 0.0, 0.0, 0.0),
       (3 / 40, 9 / 40, 0.0, 0.0, 0.0, 0.0),
       (44 / 45, -56 / 15, 32 / 9, 0.0, 0.0, 0.0),
       (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0, 0.0),
       (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0.0)),
    b=(35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84),
    c=(0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0), order=5)

TABLEAUX = {"rk4": RK4, "dp5": DP5}

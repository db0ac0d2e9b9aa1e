r"""Butcher tableaux of the fixed-step explicit Runge–Kutta integrators (``sim.integrator``).

An s-stage explicit method advances x' = f(t, x) by

.. math:: k_i = f\Big(t + c_i h,\; x + h \sum_{j<i} a_{ij} k_j\Big), \qquad
          x^+ = x + h \sum_i b_i k_i .

``"rk4"`` is the classical method (order 4, 4 stages); ``"dp5"`` the 5th-order solution of the
Dormand–Prince 5(4) pair (6 stages; its 7th, FSAL stage only serves the embedded error estimate,
which a fixed step does not use). ``"srk4"`` (the multirate policy's coarse step) is a 7-stage method of
order 4 whose stability interval on the negative real axis is [−14.5, 0] instead of RK4's [−2.79, 0]
(designed by ``tools/design_srk4.py``); ``"qsrk5"`` (the window step) a 7-stage method of order 5
whose linear transfer functions match the exact step's for hλ ∈ [−2.15, 0] (designed by
``tools/design_qsrk5.py``; both in docs/MODEL.md §4.2). All four are used by the generic step
(:func:`jaxuw.sim.integrators.explicit_rk_step`) and by the fused 2-link kernel (:mod:`jaxuw.sim.kernel`).
"""

from __future__ import annotations

from typing import NamedTuple


class Tableau(NamedTuple):
    """Coefficients of an explicit method: ``a`` strictly lower triangular (rows of length s),
    weights ``b``, nodes ``c``, and the classical ``order``."""

    a: tuple[tuple[float, ...], ...]
    b: tuple[float, ...]
    c: tuple[float, ...]
    order: int

    @property
    def stages(self) -> int:
        return len(self.b)


RK4 = Tableau(
    a=((0.0, 0.0, 0.0, 0.0), (0.5, 0.0, 0.0, 0.0), (0.0, 0.5, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0)),
    b=(1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0),
    c=(0.0, 0.5, 0.5, 1.0),
    order=4,
)

#: Dormand & Prince (1980), "A family of embedded Runge–Kutta formulae", the 5th-order weights.
DP5 = Tableau(
    a=(
        (0.0,) * 6,
        (1 / 5, 0.0, 0.0, 0.0, 0.0, 0.0),
        (3 / 40, 9 / 40, 0.0, 0.0, 0.0, 0.0),
        (44 / 45, -56 / 15, 32 / 9, 0.0, 0.0, 0.0),
        (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0, 0.0),
        (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0.0),
    ),
    b=(35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84),
    c=(0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0),
    order=5,
)

#: Extended-stability RK4 (``tools/design_srk4.py``): order 4 with 7 stages; stability function
#: R(z) = Σ_{k≤4} z^k/k! + α5 z⁵ + α6 z⁶ + α7 z⁷, α = (5.85721795e-3, 3.90448291e-4, 9.65111798e-6), chosen so
#: that |R(x)| ≤ 1 on [−14.566, 0] and ≤ 0.99 on [−14.566, −0.5]; among the tableaux with that R, one with
#: small 5th-order error coefficients (‖τ₅‖ = 3.6e-3 against RK4's 2.2e-2) and stage polynomials
#: |Q_i(x)| ≤ 1.04 on [−14.5, 0]. Its nodes c are not ordered and c₂ is slightly negative (−0.0025 h).
SRK4 = Tableau(
    a=(
        (0.0,) * 7,
        (-0.0024952316034513424, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        (0.6476816007889299, -0.6005758063862461, 0.0, 0.0, 0.0, 0.0, 0.0),
        (0.10715414045270658, -0.4591763951236774, 0.7287794735298823, 0.0, 0.0, 0.0, 0.0),
        (
            0.09052192374626596,
            -0.006425658733713512,
            0.061257077122259335,
            0.20899795145300268,
            0.0,
            0.0,
            0.0,
        ),
        (
            -0.13670308070064044,
            0.24949469879797775,
            -0.034529384346388886,
            0.27579235342961633,
            0.33932503522556623,
            0.0,
            0.0,
        ),
        (
            -0.30520344400763366,
            0.08442763070389737,
            0.3975406768200131,
            -0.04931401983020356,
            0.4266944288127602,
            0.27790855427869254,
            0.0,
        ),
    ),
    b=(
        0.11539727878444109,
        0.039080241504793875,
        -0.05592332319457543,
        0.20974959895001058,
        0.34828703211818535,
        -0.10496743340738769,
        0.4483766052445323,
    ),
    c=(
        0.0,
        -0.0024952316034513424,
        0.04710579440268381,
        0.3767572188589114,
        0.3543512935878145,
        0.693379622406131,
        0.8320538267775259,
    ),
    order=4,
)

#: Quasi-static RK5 (``tools/design_qsrk5.py``; the multirate policy's window step): order 5 with 7 stages,
#: whose linear transfer functions match the exact ones on z = hλ ∈ [−2.15, 0]: R(z) = e^z and
#: bᵀ(I − zA)⁻¹cᵏ = k! φ_{k+1}(z) for k = 1, 2 (φ_j the exponential-integrator functions), within
#: 2.1e-4 relative (DP5's R: 0.52 off at z = −2.15, 1.1e-2 at −1.34). These functions fix how a stiff
#: mode x′ = λ(x − g(t)) follows its slowly moving equilibrium g: the observer mode ê3 of the closed loop
#: (|λ| ≤ 5400 s⁻¹ over the GA box) does, and the DO-error metric f̃_T reads it (docs/MODEL.md §4.2).
#: Stable on [−4.78, 0]. Found by least squares over the 17 order conditions (held exactly) and the
#: three fits, from random starts.
QSRK5 = Tableau(
    a=(
        (0.0,) * 7,
        (0.0737843607632984, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        (-0.33154784135340615, 0.6552355816279618, 0.0, 0.0, 0.0, 0.0, 0.0),
        (-0.5862975945916773, 0.7799499362640637, -0.19250456837112462, 0.0, 0.0, 0.0, 0.0),
        (0.18172954757469545, 0.40273131783866467, 0.3875886632741513, -0.41893469973366654, 0.0, 0.0, 0.0),
        (
            0.45378898046103877,
            0.4128917409615316,
            0.14932937199295207,
            -0.6414764472000047,
            0.3760863585850884,
            0.0,
            0.0,
        ),
        (
            0.13010545981632812,
            0.2881748494921088,
            0.0709142971534773,
            -0.12799381847653712,
            0.22443763984937434,
            0.3096618301606531,
            0.0,
        ),
    ),
    b=(
        0.0825063315744042,
        0.343921138368592,
        0.08012130200720997,
        -0.1711347035337049,
        0.45658667979087114,
        -0.06994383815465607,
        0.2779430899472837,
    ),
    c=(
        0.0,
        0.0737843607632984,
        0.32368774027455566,
        0.0011477733012618119,
        0.5531148289538448,
        0.7506200048006062,
        0.8953002579954046,
    ),
    order=5,
)

TABLEAUX = {"rk4": RK4, "dp5": DP5, "srk4": SRK4, "qsrk5": QSRK5}

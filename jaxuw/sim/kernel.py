r"""The fused Runge–Kutta step of the 2-link NN-DO closed loop: the fast path of :mod:`jaxuw.sim.rollout`.

Mathematically this is :func:`jaxuw.sim.integrators.rk4_step` (or, for a ``"dp5"``, ``"srk4"`` or ``"qsrk5"``
segment — ``"qsrk5"`` and ``"srk4"`` are the default multirate window and coarse steps,
``sim.window_integrator`` and ``sim.coarse_integrator`` — :func:`~jaxuw.sim.integrators.explicit_rk_step`
with that tableau of :mod:`jaxuw.sim.tableau`) applied to
:func:`jaxuw.sim.closed_loop.closed_loop_derivative`; it is written differently so that XLA on a CPU
runs it in about half the time (``benchmarks/NOTES.md``, "Lean step"):

* **Scalar form.** Plant (eqs. 4, 30, 31, G of docs/MODEL.md §1, lumped Morison drag) and
  controller (eqs. 7–9, 13, 17–22) are written per joint with scalars, so that under ``vmap`` every
  intermediate is a ``(P,)`` array and XLA fuses them, instead of many tiny 2×2 ``dot`` and
  ``stack`` kernels (128 → 55 kernels in the loop body).
* **Span form of the weights.** The adaptive law (eq. 14) is linear in each weight row with a scalar
  coefficient, dŴ_j/dt = a_j Θ + b_j Ŵ_j with a_j = −ψ e2,j and b_j = −ψ γ_j |e2,j|. Within one
  step every stage weight and every stage slope is therefore a combination of the step's initial
  weights and the stage bases Θ_1, …, Θ_s:

  .. math:: W^{(s)}_j = c^{(s)}_{j0} W_j + \sum_{r<s} c^{(s)}_{jr} \Theta_r, \qquad
            W^{(s)}_j \cdot \Theta_s = c^{(s)}_{j0} (W_j\cdot\Theta_s) + \sum_{r<s} c^{(s)}_{jr}
            (\Theta_r\cdot\Theta_s),

  so a stage needs one small matrix-vector product [W; Θ_1..Θ_{s−1}] Θ_s and the weights are
  written once per step, W⁺ = c_0 ⊙ W + Σ_r c_r Θ_r, instead of three stage copies and four
  slopes of shape (2, N). The coefficients are the tableau's recursion applied to the coefficient vectors.
* **Time functions in one table.** φ_d, φ̇_d, φ̈_d (eq. 7's reference), M_c, C_c and v_w depend on t
  alone. ``step.time_table(t, h)`` evaluates them at the step's distinct stage times in one kernel,
  and the rollout carries the next step's table in the scan carry
  (:func:`jaxuw.sim.rollout.make_body`): computed inside the step, XLA would recompute each
  sin/cos/exp per chromosome in every fusion that reads it (48 → 40 kernels in the loop body,
  −25 % per step of the default grid side by side, benchmarks/NOTES.md "fifth session").

* **Stored stage values** (when XLA compiles each loop as one kernel, :func:`loops_are_one_kernel`).
  XLA copies cheap element-wise work into every fusion that reads it, so a stage's scalar chain
  (its state, sin/cos, torque, slopes) is recomputed in each of its consumers, and later stages
  recompute earlier ones: 19 400 fused instructions per QSRK5 step of two chromosomes (the
  code before the stored values). Dividing such a value by a run-time 1 (exact) marks it expensive,
  and XLA then computes it once and stores it: 11 900 instructions (this code), but 219 instead of
  65 fusions. Under XLA's per-kernel dispatch that costs more than
  it saves; in a one-kernel loop a fusion costs little: a QSRK5 step of 2 chromosomes per device takes
  ≈ 0.5× the time, one GA call of 4 / 8 / 16 chromosomes 0.34 / 0.68 / 0.61×
  (``benchmarks/loop_kernel_ab.py``; benchmarks/NOTES.md, "ninth session"). The sums Σh and ‖h‖² of eq. 13 are stored too, so that
  the (N,)-shaped fusion holds only −(‖h‖² − 2c_i Σh + 8c_i²)/μ² and its exponential. (Splitting
  that exponent as c_i u − v − 8c_i²/μ², u = 2Σh/μ², v = ‖h‖²/μ², is cheaper still but rounds
  differently, and for the GA's best gains it made the uniform reference's fitness jump by 1 %
  on one device: NOTES, "ninth session".)

Equal to the reference step up to rounding (tested in ``tests/test_kernel.py``: one step to 1e-12,
rollouts to 1e-9 relative for well-conditioned gains). Used by :func:`jaxuw.sim.rollout.rollout_metrics`
and :func:`~jaxuw.sim.rollout.rollout_trace` when :func:`applies` (the paper's configuration and any
change of its numbers); ``sim.kernel = "generic"`` turns it off.
"""

from __future__ import annotations

from typing import Optional

import jax
import jax.numpy as jnp

from jaxuw.control import controller as C
from jaxuw.model import plant as P
from jaxuw.model.task import desired_trajectory
from jaxuw.sim.closed_loop import ClosedLoopState, Signals
from jaxuw.params import Controller, Plant, SimSettings
from jaxuw.sim.tableau import TABLEAUX
from jaxuw.run.xla_setup import loops_are_one_kernel  # noqa: F401  (re-exported: kernel.loops_are_one_kernel)


def applies(plant: Plant, ctrl: Controller, sim: SimSettings) -> bool:
    """Whether the fused step covers this configuration: NN-DO, two links with the closed-form model,
    lumped drag, diagonal RBF centres, an integrator with a tableau (``rk4``, ``dp5``, ``srk4``, ``qsrk5``; the rollout passes
    each segment's method as ``sim.integrator``), and ``sim.kernel == "auto"``."""
    return (sim.kernel == "auto" and sim.integrator in TABLEAUX and ctrl.kind == "nn-do"
            and ctrl.centres == "diagonal" and plant.drag_model == "lumped" and plant.n_links == 2
            and not P.uses_generic_model(plant))


def make_step(gains, plant: Plant, task, ctrl: Controller, centres, integrator="rk4",
              store_stage_values: Optional[bool] = None):
    """Build ``step(t, x, h) -> (x⁺, Signals at t)`` for one instance (``vmap`` it at the edge), one
    step of the tableau ``TABLEAUX[integrator]`` (:mod:`jaxuw.sim.tableau`).

    ``integrator`` may also be a tuple of names of methods with the same number of stages: a
    *switched* step, ``step(t, x, h, table, method)``, whose tableau is ``integrator[method]`` for a
    traced int ``method`` (default: the last), so that one loop body serves every segment of the
    multirate grid (:func:`jaxuw.sim.rollout.rollout_metrics`) and XLA compiles the step once, not once
    per method; ``step.time_table(t, h, method)`` then has one column per stage. The coefficients
    enter as run-time values (a 7 × 7 select per step), with the same products a·h, so a switched
    step gives the fixed one's values (tested).

    ``step.signals(t, x)`` returns the Signals at (t, x) alone (the first stage only: a rollout's final
    sample, whose other stages would only be traced and then dropped by XLA; 1.04 → 0.68 s of tracing
    per GA program, the same bits).

    ``x`` is a :class:`~jaxuw.sim.closed_loop.ClosedLoopState`; ``centres`` the (N, 8) diagonal centres.
    Everything that does not change along the rollout (mass properties, RBF centre values) is computed
    here, once. ``store_stage_values`` (default: :func:`loops_are_one_kernel`) has XLA compute each
    stage's scalar values once and store them (module docstring); it changes no formula, only how
    XLA fuses (and so rounds) the arithmetic. It takes effect where the gains are traced (under
    ``jit``, as in every rollout); with concrete gains XLA folds the division away.
    """
    if store_stage_values is None:
        store_stage_values = loops_are_one_kernel()
    c = centres[:, 0]  # diagonal layout: o_i = c_i (1, …, 1)
    mp = P.mass_properties(plant)
    m2 = mp.m[1]
    l1, lc1, lc2 = mp.l[0], mp.lc[0], mp.lc[1]
    # eq. 30: M22, the constant part of M11, and h = m2 l1 lc2 (eq. 31)
    m22 = m2 * lc2**2 + mp.inertia[1]
    m11c = mp.m[0] * lc1**2 + mp.inertia[0] + m2 * l1**2 + m22
    hc = m2 * l1 * lc2
    w1, w2 = plant.g * mp.weight[0], plant.g * mp.weight[1]  # weights (dry by default: buoyancy cancels added mass)
    kd1 = 0.5 * plant.rho * plant.cd * mp.area[0]  # ½ ρ C_d A_i (eq. 3)
    kd2 = 0.5 * plant.rho * plant.cd * mp.area[1]
    K1, K2, B, psi = gains.K1, gains.K2, gains.B, gains.psi
    gam1, gam2 = gains.gamma[0], gains.gamma[1]
    inv_mu2 = 1.0 / gains.mu**2
    n_in = 8.0  # 4n inputs of the network
    unit = 1.0 + 0.0 * K1  # a run-time 1 (gains are traced): x / unit == x exactly, and XLA cannot fold it
    if store_stage_values:
        def stored(*vals):
            """The values, computed once and stored (a division by a run-time 1 is exact, and XLA does
            not copy a division into its consumers)."""
            return tuple(v / unit for v in vals)
    else:
        def stored(*vals):
            return vals
    do_paper = ctrl.do_error == "paper"
    switched = not isinstance(integrator, str)
    tabs = [TABLEAUX[name] for name in (integrator if switched else (integrator,))]
    n_stages = tabs[0].stages
    if any(t.stages != n_stages for t in tabs):
        raise ValueError(f"a switched step needs methods with one number of stages (got {integrator})")
    tab = tabs[0]
    if switched:  # the union of the tableaux' nonzero patterns; the values are chosen per step
        nonzero_a = [[any(t.a[i][j] != 0.0 for t in tabs) for j in range(n_stages)] for i in range(n_stages)]
        nonzero_b = [any(t.b[i] != 0.0 for t in tabs) for i in range(n_stages)]
        nodes, node_of = None, list(range(n_stages))  # one time-table column per stage
    else:
        nonzero_a = [[v != 0.0 for v in row] for row in tab.a]
        nonzero_b = [v != 0.0 for v in tab.b]
        nodes = sorted(set(tab.c))  # distinct stage times t + c h of one step
        node_of = [nodes.index(c) for c in tab.c]

    def coefficients(method):
        """(a, b, c) of the step: Python floats for a fixed step, traced scalars chosen by ``method``
        for a switched one."""
        if not switched:
            return tab.a, tab.b, tab.c
        m = jnp.asarray(len(tabs) - 1 if method is None else method)
        pick = lambda rows: jnp.select([m == i for i in range(len(tabs) - 1)],  # noqa: E731
                                       [jnp.asarray(r, unit.dtype) for r in rows[:-1]], jnp.asarray(rows[-1], unit.dtype))
        a, b, c = pick([t.a for t in tabs]), pick([t.b for t in tabs]), pick([t.c for t in tabs])
        return ([[a[i, j] for j in range(n_stages)] for i in range(n_stages)], [b[i] for i in range(n_stages)],
                [c[i] for i in range(n_stages)])

    def time_table(t, h, method=None):
        """The closed loop's functions of time alone at the step's distinct stage times t + c_i h,
        (10, len(nodes)) (a switched step: (10, stages), column i at t + c_i h): φ_d, φ̇_d, φ̈_d per
        joint, M_c, C_c and v_w (x, y), as one XLA kernel."""
        if switched:
            tt = t + jnp.stack(coefficients(method)[2]).astype(jnp.result_type(t)) * h
        else:
            tt = t + jnp.asarray(nodes, jnp.result_type(t)) * h
        cur = plant.current
        speed = (cur.base + cur.step / (1.0 + jnp.exp(cur.steepness * (cur.step_time - tt)))
                 + cur.oscillation_amplitude * sincos(cur.oscillation_frequency * tt)[0])  # Fig. 5
        vw = speed[None, :] * jnp.stack([jnp.cos(cur.direction), jnp.sin(cur.direction)])[:, None]
        if task.trajectory == "waypoints":  # the spline: φ_d, φ̇_d, φ̈_d of its own evaluation
            r = jax.vmap(lambda ti: desired_trajectory(task, ti), out_axes=1)(tt)
            ref = jnp.concatenate([r.phi, r.dphi, r.ddphi])
            mc, cc = C.nominal_model(ctrl, tt)
            return jnp.concatenate([ref, mc[None], cc[None], vw])
        # rows of off + amp·sin(freq t + phase) or amp·cos(…): φ_d (7), φ̇_d, φ̈_d per joint; M_c, C_c (§5)
        a, w, ph, off = task.amplitude, task.frequency, task.phase, task.offset
        zero, one = jnp.zeros_like(w[0]), jnp.ones_like(w[0])
        freq = jnp.stack([w[0], w[1], w[0], w[1], w[0], w[1], one, one])
        phase = jnp.stack([ph[0], ph[1], ph[0], ph[1], ph[0], ph[1], zero, zero])
        offset = jnp.stack([off[0], off[1], zero, zero, zero, zero, one * ctrl.mc_offset, one * ctrl.cc_offset])
        amp = jnp.stack([a[0], a[1], a[0] * w[0], a[1] * w[1], -a[0] * w[0] * w[0], -a[1] * w[1] * w[1],
                         one * ctrl.mc_amplitude, one * ctrl.cc_amplitude])
        use_cos = jnp.array([False, False, True, True, False, False, False, True])
        arg = freq[:, None] * tt[None, :] + phase[:, None]
        sn, cs = sincos(arg)  # not libm's scalar calls: ~8 % of a one-kernel step (NOTES, ninth session)
        return jnp.concatenate([offset[:, None] + amp[:, None] * jnp.where(use_cos[:, None], cs, sn), vw])

    def stage(tf, p1, p2, d1, d2, e31, e32, network):
        """ẋ at (t, x) without Ŵ, given ``tf``, the column of ``time_table`` for t:
        ``network(Θ) -> (Ŵ_1·Θ, Ŵ_2·Θ)`` supplies the NN output."""
        p1, p2, d1, d2, e31, e32 = stored(p1, p2, d1, d2, e31, e32)
        ref = [tf[i] for i in range(6)]
        mc, cc = tf[6], tf[7]
        e11, e12 = p1 - ref[0], p2 - ref[1]  # eq. 7
        al1, al2 = -K1 * e11 + ref[2], -K1 * e12 + ref[3]  # eq. 8
        e21, e22 = d1 - al1, d2 - al2  # eq. 9
        da1, da2 = -K1 * (d1 - ref[2]) + ref[4], -K1 * (d2 - ref[3]) + ref[5]
        # eq. 13, diagonal centres: ‖h − c_i 1‖² = ‖h‖² − 2 c_i Σh + 8 c_i²
        hsum = p1 + p2 + d1 + d2 + al1 + al2 + da1 + da2
        hsq = p1 * p1 + p2 * p2 + d1 * d1 + d2 * d2 + al1 * al1 + al2 * al2 + da1 * da1 + da2 * da2
        hsum, hsq = stored(hsum, hsq)  # so that the (N,)-shaped fusion holds only eq. 13's arithmetic
        theta = jnp.exp(-(hsq - 2.0 * c * hsum + n_in * c * c) * inv_mu2)
        nn1, nn2 = network(theta)
        # water current (Fig. 5) and lumped Morison drag at the link centres (eqs. 2, 3)
        vw = jnp.stack([tf[8], tf[9]])
        s1, c1 = sincos(p1)
        s2, c2 = sincos(p2)
        s12, c12 = sincos(p1 + p2)
        s1, c1, s2, c2, s12, c12 = stored(s1, c1, s2, c2, s12, c12)
        j1x, j1y = -lc1 * s1, lc1 * c1  # J1 = [[j1x, 0], [j1y, 0]]
        j2x1, j2x2 = -l1 * s1 - lc2 * s12, -lc2 * s12  # J2 rows
        j2y1, j2y2 = l1 * c1 + lc2 * c12, lc2 * c12
        u1x, u1y = j1x * d1 - vw[0], j1y * d1 - vw[1]
        u2x, u2y = j2x1 * d1 + j2x2 * d2 - vw[0], j2y1 * d1 + j2y2 * d2 - vw[1]
        n1, n2 = _norm(u1x, u1y), _norm(u2x, u2y)
        f1x, f1y = kd1 * n1 * u1x, kd1 * n1 * u1y
        f2x, f2y = kd2 * n2 * u2x, kd2 * n2 * u2y
        fd1 = j1x * f1x + j1y * f1y + j2x1 * f2x + j2y1 * f2y  # f_dis = Σ J_iᵀ f_i
        fd2 = j2x2 * f2x + j2y2 * f2y
        # observer output (eqs. 17, 19) and control law (eq. 22)
        fh1, fh2 = e31 - B * e21, e32 - B * e22
        tau1 = -e11 - K2 * e21 + cc * al1 + nn1 + fh1
        tau2 = -e12 - K2 * e22 + cc * al2 + nn2 + fh2
        tau1, tau2, fd1, fd2 = stored(tau1, tau2, fd1, fd2)
        # eq. 4 with the closed-form M (30), C φ̇ (31), G; explicit 2×2 solve
        h = hc * s2
        b1 = tau1 - fd1 + h * d2 * d1 + h * (d1 + d2) * d2 - (w1 * lc1 + w2 * l1) * c1 - w2 * lc2 * c12
        b2 = tau2 - fd2 - h * d1 * d1 - w2 * lc2 * c12
        M11, M12 = m11c + 2.0 * hc * c2, m22 + hc * c2
        det = M11 * m22 - M12 * M12
        dd1, dd2 = (m22 * b1 - M12 * b2) / det, (M11 * b2 - M12 * b1) / det
        de31, de32 = B / mc * (tau1 - cc * d1 - fh1), B / mc * (tau2 - cc * d2 - fh2)  # eqs. 18, 20
        if do_paper:  # f̃_T = f̂_T − f_T, f_T = τ − C_c φ̇ − M_c ė2 − ŴᵀΘ (docs/MODEL.md §3)
            ft1 = fh1 - (tau1 - cc * d1 - mc * (dd1 - da1) - nn1)
            ft2 = fh2 - (tau2 - cc * d2 - mc * (dd2 - da2) - nn2)
        else:
            ft1, ft2 = fh1 - fd1, fh2 - fd2
        de31, de32 = stored(de31, de32)  # (d1, d2 are stored stage inputs; dd1, dd2 divisions already)
        slope = (d1, d2, dd1, dd2, de31, de32)
        la1, lb1, la2, lb2 = stored(-psi * e21, -psi * gam1 * jnp.abs(e21), -psi * e22, -psi * gam2 * jnp.abs(e22))
        law = ((la1, lb1), (la2, lb2))  # eq. 14
        sig = Signals(jnp.stack([ref[0], ref[1]]), jnp.stack([tau1, tau2]), jnp.stack([fd1, fd2]),
                      jnp.stack([fh1, fh2]), jnp.stack([ft1, ft2]), jnp.stack([e11, e12]), vw)
        return slope, theta, law, sig

    def step(t, x: ClosedLoopState, h, table=None, method=None, signals_only=False):
        """One step from (t, x); ``table`` = ``time_table(t, h, method)`` when the caller has it (the
        rollout carries it from the step before, so that XLA does not recompute the time functions in
        every fusion that reads them); ``method``: a switched step's tableau index.
        ``signals_only``: stop after the first stage and return ``(None, Signals at t)``."""
        table = time_table(t, h, method) if table is None else table
        ta, tb, _ = coefficients(method)
        W, e3 = x.ctrl
        x0 = (x.phi[0], x.phi[1], x.dphi[0], x.dphi[1], e3[0], e3[1])
        thetas, slopes, wslopes = [], [], []  # wslopes: per joint (coefficient of W, coefficients of Θ_r)
        sig0 = None
        for s in range(n_stages):
            if s == 0:
                xs, cw, cth = x0, (1.0, 1.0), ((), ())
            else:  # x + h Σ_r a_sr k_r, and the same combination of the weights' coefficient vectors
                nz = [(r, ta[s][r] * h) for r in range(s) if nonzero_a[s][r]]
                xs = tuple(xi + sum(a * slopes[r][i] for r, a in nz) for i, xi in enumerate(x0))
                cw = tuple(1.0 + sum(a * wslopes[r][0][j] for r, a in nz) for j in range(2))
                cth = tuple(tuple(sum(a * wslopes[r][1][j][q] for r, a in nz if q <= r) for q in range(s))
                            for j in range(2))

            def network(theta, s=s, cw=cw, cth=cth):
                rows = jnp.stack([W[0], W[1], *thetas]) if s else W
                dots = rows @ theta  # [W_1·Θ, W_2·Θ, Θ_1·Θ, …, Θ_{s-1}·Θ]
                return tuple(cw[j] * dots[j] + sum(cth[j][r] * dots[2 + r] for r in range(s)) for j in range(2))

            slope, theta, law, sig = stage(table[:, node_of[s]], *xs, network)
            if s == 0:
                sig0 = sig
                if signals_only:
                    return None, sig0
            thetas.append(theta)
            slopes.append(slope)
            # slope of W_j at this stage: a_j Θ_s + b_j W_j^(s), in the basis (W_j, Θ_1..Θ_s)
            wslopes.append((tuple(law[j][1] * cw[j] for j in range(2)),
                            tuple(tuple(law[j][1] * v for v in cth[j]) + (law[j][0],) for j in range(2))))
        wb = [(s, tb[s]) for s in range(n_stages) if nonzero_b[s]]
        new = [xi + h * sum(w * slopes[s][i] for s, w in wb) for i, xi in enumerate(x0)]
        rows = []
        for j in range(2):
            cw = 1.0 + h * sum(w * wslopes[s][0][j] for s, w in wb)
            cth = [h * sum(w * wslopes[s][1][j][r] for s, w in wb if s >= r) for r in range(n_stages)]
            rows.append(cw * W[j] + sum(cth[r] * thetas[r] for r in range(n_stages)))
        x_new = ClosedLoopState(jnp.stack(new[0:2]), jnp.stack(new[2:4]),
                                C.NNDOState(jnp.stack(rows), jnp.stack(new[4:6])))
        return x_new, sig0

    step.time_table = time_table
    step.signals = lambda t, x: step(t, x, 0.0, signals_only=True)[1]
    return step


# fdlibm's minimax polynomials on [−π/4, π/4] (k_sin.c, k_cos.c) and its two-part π/2 (e_rem_pio2.c)
_SIN = (-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
        2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10)
_COS = (4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05,
        -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11)
_TWO_OVER_PI = 6.36619772367581382433e-01
_PIO2_HI, _PIO2_LO = 1.57079632673412561417e+00, 6.07710050650619224932e-11  # π/2 = hi + lo, hi has 33 bits


def sincos(x):
    r"""(sin x, cos x) in plain arithmetic that XLA vectorises and fuses, within 2 ulp of libm for
    |x| ≤ 1e6 (``tests/test_kernel.py::test_sincos_matches_numpy``); NaN for non-finite x. Used for
    the state angles and for the time table (ω t + phase: 1e6 rad is 1e5 s at 10 rad/s).

    XLA on a CPU calls libm's scalar ``sincos`` for float64, once per element of every fusion that
    uses the value (it duplicates cheap element-wise ops into each consumer): about a tenth of a
    batch-of-8 step (``perf``, benchmarks/NOTES.md). Here: k = round(2x/π), r = x − k·π/2 in two
    parts (exact products for |k| < 2²⁰), the fdlibm polynomials for sin r and cos r, and the quadrant
    k mod 4 picks (±sin r, ±cos r).
    """
    k = jnp.round(x * _TWO_OVER_PI)
    r = (x - k * _PIO2_HI) - k * _PIO2_LO
    z = r * r
    ps, pc = _SIN[-1], _COS[-1]
    for a, b in zip(_SIN[-2::-1], _COS[-2::-1]):
        ps, pc = a + z * ps, b + z * pc
    s = r + r * z * ps
    c = 1.0 - 0.5 * z + z * z * pc
    q = k - 4.0 * jnp.floor(0.25 * k)  # quadrant 0..3
    sin = jnp.where(q == 0, s, jnp.where(q == 1, c, jnp.where(q == 2, -s, -c)))
    cos = jnp.where(q == 0, c, jnp.where(q == 1, -s, jnp.where(q == 2, -c, s)))
    return sin, cos


def _norm(ux, uy):
    """‖(ux, uy)‖ with a zero (not NaN) gradient at 0, as :func:`jaxuw.model.plant.safe_norm`."""
    sq = ux * ux + uy * uy
    pos = sq > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)

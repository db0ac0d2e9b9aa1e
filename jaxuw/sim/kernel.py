r"""The fused Runge–Kutta step of the 2-link NN-DO closed loop: the fast path of :mod:`jaxuw.sim.rollout`.

Mathematically this is :func:`jaxuw.sim.integrators.explicit_rk_step` with a tableau of
:mod:`jaxuw.sim.tableau` applied to :func:`jaxuw.sim.closed_loop.closed_loop_derivative`. Every
equation is the one definition in :mod:`jaxuw.model` and :mod:`jaxuw.control` (the closed form's
scalar form :mod:`jaxuw.model.two_link`, the controller's element-wise equations); what is written
here is only what belongs to the solver, arranged so that XLA on a CPU runs it fast:

* **Scalar form.** The stage evaluates the plant and the controller per joint, with scalars, so that
  under ``vmap`` every intermediate is a ``(P,)`` array and XLA fuses them, instead of many tiny 2×2
  ``dot`` and ``stack`` kernels.
* **Span form of the weights.** The adaptive law (eq. 14) is linear in each weight row with a scalar
  coefficient, dŴ_j/dt = a_j Θ + b_j Ŵ_j with a_j = −ψ e2,j and b_j = −ψ γ_j |e2,j|
  (:func:`jaxuw.control.controller.adaptive_law_coefficients`). Within one step every stage weight and
  every stage slope is therefore a combination of the step's initial weights and the stage bases
  Θ_1, …, Θ_s:

  .. math:: W^{(s)}_j = c^{(s)}_{j0} W_j + \sum_{r<s} c^{(s)}_{jr} \Theta_r, \qquad
            W^{(s)}_j \cdot \Theta_s = c^{(s)}_{j0} (W_j\cdot\Theta_s) + \sum_{r<s} c^{(s)}_{jr}
            (\Theta_r\cdot\Theta_s),

  so a stage needs one small matrix-vector product [W; Θ_1..Θ_{s−1}] Θ_s and the weights are
  written once per step, W⁺ = c_0 ⊙ W + Σ_r c_r Θ_r, instead of a stage copy and a slope of shape
  (2, N) per stage. The coefficients are the tableau's recursion applied to the coefficient vectors.
* **Time functions in one table.** φ_d, φ̇_d, φ̈_d, M_c, C_c and v_w depend on t alone.
  :meth:`FusedStepper.time_table` evaluates the model's functions of them at the step's distinct
  stage times in one kernel, and the rollout carries the next step's table in the scan carry:
  computed inside the step, XLA would recompute each sin/cos/exp per chromosome in every fusion
  that reads it.
* **Stored stage values** (``sim.stage_values = "stored"``). XLA copies cheap element-wise work
  into every fusion that reads it, so a stage's scalar chain (its state, sin/cos, torque, slopes) is
  recomputed in each of its consumers, and later stages recompute earlier ones. Dividing such a
  value by a run-time 1 (exact) marks it expensive, and XLA then computes it once and stores it:
  fewer instructions (``tests/test_kernel.py::test_stored_stage_values_cut_the_fused_arithmetic``)
  but more fusions, which pays where XLA compiles each loop as one kernel
  (:mod:`jaxuw.run.xla_setup`). The sums Σh and ‖h‖² of eq. 13 are stored too, so that the
  (N,)-shaped fusion holds only eq. 13's exponent and its exponential.

Equal to the reference step up to rounding (``tests/test_kernel.py``: one step to 1e-12, rollouts to
1e-9 relative for well-conditioned gains). Used by :mod:`jaxuw.sim.rollout` where :func:`applies`;
``sim.kernel = "generic"`` turns it off.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp

from jaxuw.config.controller import Actuators, Controller, Sensors
from jaxuw.config.params import Current, Plant, Task
from jaxuw.config.schema import fused_roles
from jaxuw.config.sim import SimSettings
from jaxuw.control import controller as C
from jaxuw.control.laws import Signals
from jaxuw.model import plant as P
from jaxuw.model import two_link
from jaxuw.model.task import Reference, desired_trajectory
from jaxuw.sim.closed_loop import ClosedLoopState
from jaxuw.sim.tableau import TABLEAUX

#: Every configuration field's role in the fused step, from its schema entry (``fused`` of
#: :func:`jaxuw.config.schema.param`): ``SUPPORTED`` (every value works and ``tests/test_kernel.py``
#: compares the fused step with the generic one under a changed value), ``NOT_IN_THE_STEP`` (the field
#: shapes the grid, the run or the machine, not a step), or the values the fused step needs (with another
#: value the rollout takes the generic step: :func:`applies`).
FUSED_FIELDS = {
    name: fused_roles(cls)
    for name, cls in (
        ("plant", Plant),
        ("current", Current),
        ("controller", Controller),
        ("actuators", Actuators),
        ("sensors", Sensors),
        ("task", Task),
        ("sim", SimSettings),
    )
}


def applies(plant: Plant, ctrl: Controller, sim: SimSettings) -> bool:
    """Whether the fused step covers this configuration: each field of :data:`FUSED_FIELDS` that needs
    values has one of them (NN-DO, diagonal RBF centres, lumped drag, the closed-form model, a method
    with a tableau: the rollout passes each segment's method as ``sim.integrator``, ``sim.kernel ==
    "auto"``), and the arm has two links."""
    sections = {"plant": plant, "controller": ctrl, "sim": sim}
    for name, obj in sections.items():
        for field, rule in FUSED_FIELDS[name].items():
            if isinstance(rule, tuple) and getattr(obj, field) not in rule:
                return False
    return plant.n_links == 2 and not P.uses_generic_model(plant)


def time_table_of(plant: Plant, task, ctrl: Controller, tt):
    """The closed loop's functions of time alone at the times ``tt`` (K,), shape (10, K): φ_d, φ̇_d, φ̈_d
    per joint (eq. 7's reference, :func:`jaxuw.model.task.desired_trajectory`), M_c, C_c
    (:func:`jaxuw.control.controller.nominal_model`) and v_w (x, y) (:func:`jaxuw.model.plant.water_current`)."""
    ref = jax.vmap(lambda ti: desired_trajectory(task, ti), out_axes=1)(tt)
    mc, cc = C.nominal_model(ctrl, tt)
    vw = jax.vmap(lambda ti: P.water_current(plant.current, ti), out_axes=1)(tt)
    return jnp.concatenate([ref.phi, ref.dphi, ref.ddphi, mc[None], cc[None], vw])


class FusedStepper:
    """One step of a Runge–Kutta tableau of :mod:`jaxuw.sim.tableau` on the 2-link NN-DO closed loop, for one
    instance (``vmap`` it at the edge): the fast path of :mod:`jaxuw.sim.rollout` (module docstring).

    ``methods`` is a method name (a fixed step) or a tuple of names of methods with the same number of
    stages: a *switched* step, whose tableau is ``methods[method]`` for a traced int ``method``
    (default: the last), so that one loop body serves every segment of the multirate grid and XLA
    compiles the step once. The coefficients then enter as run-time values (a 7 × 7 select per step),
    with the same products a·h, so a switched step gives the fixed one's values (tested).

    ``centres`` are the (N, 8) diagonal centres. Everything that does not change along the rollout
    (the closed form's constants, the centre values, 1/μ²) is computed here, once.
    ``store_stage_values`` has XLA compute each stage's scalar values once and store them (module
    docstring); it changes no formula, only how XLA fuses (and so rounds) the arithmetic. It takes
    effect where the gains are traced (under ``jit``, as in every rollout); with concrete gains XLA
    folds the division away.
    """

    has_time_table = True

    def __init__(
        self,
        gains,
        plant: Plant,
        task,
        ctrl: Controller,
        centres,
        methods: str | Sequence[str] = "rk4",
        store_stage_values: bool = True,
    ):
        self.gains, self.plant, self.task, self.ctrl = gains, plant, task, ctrl
        self.store_stage_values = bool(store_stage_values)
        self.c = centres[:, 0]  # diagonal layout: o_i = c_i (1, …, 1)
        self.k = two_link.constants(plant)
        self.inv_mu2 = 1.0 / gains.mu**2
        self.unit = 1.0 + 0.0 * gains.K1  # a run-time 1 (gains are traced): x / unit == x exactly
        self.switched = not isinstance(methods, str)
        self.methods = tuple(methods) if self.switched else (methods,)
        tabs = [TABLEAUX[name] for name in self.methods]
        self.n_stages = tabs[0].stages
        if any(t.stages != self.n_stages for t in tabs):
            raise ValueError(f"a switched step needs methods with one number of stages (got {methods})")
        self.tableaux = tabs
        n = self.n_stages
        if self.switched:  # the union of the tableaux' nonzero patterns; the values are chosen per step
            self.nonzero_a = [[any(t.a[i][j] != 0.0 for t in tabs) for j in range(n)] for i in range(n)]
            self.nonzero_b = [any(t.b[i] != 0.0 for t in tabs) for i in range(n)]
            self.nodes, self.node_of = None, list(range(n))  # one time-table column per stage
        else:
            tab = tabs[0]
            self.nonzero_a = [[v != 0.0 for v in row] for row in tab.a]
            self.nonzero_b = [v != 0.0 for v in tab.b]
            self.nodes = sorted(set(tab.c))  # distinct stage times t + c h of one step
            self.node_of = [self.nodes.index(c) for c in tab.c]

    # ------------------------------------------------------------------ tableau and time table
    def coefficients(self, method=None):
        """(a, b, c) of the step: Python floats for a fixed step, traced scalars chosen by ``method``
        for a switched one."""
        if not self.switched:
            tab = self.tableaux[0]
            return tab.a, tab.b, tab.c
        tabs, n, dt = self.tableaux, self.n_stages, self.unit.dtype
        m = jnp.asarray(len(tabs) - 1 if method is None else method)

        def pick(rows):
            return jnp.select(
                [m == i for i in range(len(tabs) - 1)],
                [jnp.asarray(r, dt) for r in rows[:-1]],
                jnp.asarray(rows[-1], dt),
            )

        a, b, c = pick([t.a for t in tabs]), pick([t.b for t in tabs]), pick([t.c for t in tabs])
        return (
            [[a[i, j] for j in range(n)] for i in range(n)],
            [b[i] for i in range(n)],
            [c[i] for i in range(n)],
        )

    def time_table(self, t, h, method=None):
        """:func:`time_table_of` at the step's distinct stage times t + c_i h, (10, len(nodes)) (a
        switched step: (10, stages), column i at t + c_i h), as one XLA kernel. The rollout carries the
        next step's table from the step before."""
        if self.switched:
            tt = t + jnp.stack(self.coefficients(method)[2]).astype(jnp.result_type(t)) * h
        else:
            tt = t + jnp.asarray(self.nodes, jnp.result_type(t)) * h
        return time_table_of(self.plant, self.task, self.ctrl, tt)

    # ------------------------------------------------------------------ one stage
    def stored(self, *vals):
        """The values, computed once and stored when ``store_stage_values`` (a division by a run-time 1
        is exact, and XLA does not copy a division into its consumers)."""
        return tuple(v / self.unit for v in vals) if self.store_stage_values else vals

    def stage(self, tf, p1, p2, d1, d2, e31, e32, network):
        """ẋ at (t, x) without Ŵ, given ``tf``, the column of :meth:`time_table` for t:
        ``network(Θ) -> (Ŵ_1·Θ, Ŵ_2·Θ)`` supplies the NN output. Returns (slopes, Θ, the adaptive law's
        coefficients per joint, Signals). Every equation is the model's or the controller's function."""
        g, k, stored = self.gains, self.k, self.stored
        p1, p2, d1, d2, e31, e32 = stored(p1, p2, d1, d2, e31, e32)
        mc, cc, vwx, vwy = tf[6], tf[7], tf[8], tf[9]
        er1 = C.tracking_errors(g, Reference(tf[0], tf[2], tf[4]), p1, d1)  # eqs. 7–9, joint 1
        er2 = C.tracking_errors(g, Reference(tf[1], tf[3], tf[5]), p2, d2)
        h = C.rbf_input((p1, p2), (d1, d2), (er1.alpha, er2.alpha), (er1.dalpha, er2.dalpha))
        hsum, hsq = stored(*C.rbf_input_sums(h))
        theta = C.rbf_basis_diagonal(hsum, hsq, self.c, self.inv_mu2, len(h))  # eq. 13
        nn1, nn2 = network(theta)
        tr = two_link.Trig(*stored(*two_link.trig(p1, p2)))
        fd1, fd2 = two_link.lumped_drag_entries(k, tr, d1, d2, vwx, vwy)  # eqs. 2, 3
        fh1, fh2 = (
            C.disturbance_observer(g, e31, er1.e2),
            C.disturbance_observer(g, e32, er2.e2),
        )  # eqs. 17, 19
        tau1 = C.control_law(g, cc, er1, nn1, fh1)  # eq. 22
        tau2 = C.control_law(g, cc, er2, nn2, fh2)
        tau1, tau2, fd1, fd2 = stored(tau1, tau2, fd1, fd2)
        dd1, dd2 = two_link.acceleration_entries(k, tr, d1, d2, tau1 - fd1, tau2 - fd2)  # eq. 4
        de31, de32 = stored(
            C.disturbance_observer_dynamics(g, mc, cc, tau1, d1, fh1),  # eqs. 18, 20
            C.disturbance_observer_dynamics(g, mc, cc, tau2, d2, fh2),
        )
        do = self.ctrl.do_error
        ft1 = C.observer_error(do, fh1, tau1, cc, mc, d1, dd1, er1.dalpha, nn1, fd1)
        ft2 = C.observer_error(do, fh2, tau2, cc, mc, d2, dd2, er2.dalpha, nn2, fd2)
        law = (
            stored(*C.adaptive_law_coefficients(g.psi, g.gamma[0], er1.e2)),  # eq. 14
            stored(*C.adaptive_law_coefficients(g.psi, g.gamma[1], er2.e2)),
        )
        sig = Signals(
            jnp.stack([tf[0], tf[1]]),
            jnp.stack([tau1, tau2]),
            jnp.stack([fd1, fd2]),
            jnp.stack([fh1, fh2]),
            jnp.stack([ft1, ft2]),
            jnp.stack([er1.e1, er2.e1]),
            jnp.stack([vwx, vwy]),
        )
        return (d1, d2, dd1, dd2, de31, de32), theta, law, sig

    # ------------------------------------------------------------------ the step
    def step(self, t, x: ClosedLoopState, h, table=None, method=None, signals_only: bool = False):
        """One step from (t, x): ``(x⁺, Signals at t)``. ``table`` = :meth:`time_table` ``(t, h, method)``
        when the caller has it (the rollout carries it from the step before, so that XLA does not
        recompute the time functions in every fusion that reads them); ``method``: a switched step's
        tableau index. ``signals_only``: stop after the first stage and return ``(None, Signals at t)``."""
        table = self.time_table(t, h, method) if table is None else table
        ta, tb, _ = self.coefficients(method)
        n_stages, nonzero_a, nonzero_b = self.n_stages, self.nonzero_a, self.nonzero_b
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
                cth = tuple(
                    tuple(sum(a * wslopes[r][1][j][q] for r, a in nz if q <= r) for q in range(s))
                    for j in range(2)
                )

            def network(theta, s=s, cw=cw, cth=cth):
                rows = jnp.stack([W[0], W[1], *thetas]) if s else W
                dots = rows @ theta  # [W_1·Θ, W_2·Θ, Θ_1·Θ, …, Θ_{s-1}·Θ]
                return tuple(
                    cw[j] * dots[j] + sum(cth[j][r] * dots[2 + r] for r in range(s)) for j in range(2)
                )

            slope, theta, law, sig = self.stage(table[:, self.node_of[s]], *xs, network)
            if s == 0:
                sig0 = sig
                if signals_only:
                    return None, sig0
            thetas.append(theta)
            slopes.append(slope)
            # slope of W_j at this stage: a_j Θ_s + b_j W_j^(s), in the basis (W_j, Θ_1..Θ_s)
            wslopes.append(
                (
                    tuple(law[j][1] * cw[j] for j in range(2)),
                    tuple(tuple(law[j][1] * v for v in cth[j]) + (law[j][0],) for j in range(2)),
                )
            )
        wb = [(s, tb[s]) for s in range(n_stages) if nonzero_b[s]]
        new = [xi + h * sum(w * slopes[s][i] for s, w in wb) for i, xi in enumerate(x0)]
        rows = []
        for j in range(2):
            cw = 1.0 + h * sum(w * wslopes[s][0][j] for s, w in wb)
            cth = [h * sum(w * wslopes[s][1][j][r] for s, w in wb if s >= r) for r in range(n_stages)]
            rows.append(cw * W[j] + sum(cth[r] * thetas[r] for r in range(n_stages)))
        x_new = ClosedLoopState(
            jnp.stack(new[0:2]), jnp.stack(new[2:4]), C.NNDOState(jnp.stack(rows), jnp.stack(new[4:6]))
        )
        return x_new, sig0

    __call__ = step

    def signals(self, t, x: ClosedLoopState) -> Signals:
        """The Signals at (t, x) alone: the first stage only, without the step (trace mode shapes its
        record buffers with it)."""
        return self.step(t, x, 0.0, signals_only=True)[1]

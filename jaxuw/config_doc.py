"""The configuration reference: every key of the TOML schema with its type, default, unit, allowed values
and meaning, rendered as the Markdown page ``docs/reference/configuration.md``.

The keys come from the parameter types themselves (:class:`jaxuw.config.Config` and the dataclasses it
holds), the defaults from ``Config()``, the allowed values from :data:`jaxuw.config_rules.CHOICES` and
:data:`jaxuw.config_rules.RULES`; only the unit and the one-line meaning are written here, in
:data:`DOCS`. ``tests/test_config_reference.py`` fails when a key has no entry in :data:`DOCS` or the
committed page differs from :func:`reference_markdown`. Regenerate the page with::

    python -m jaxuw.config_doc docs/reference/configuration.md
"""

from __future__ import annotations

import dataclasses
import sys

from jaxuw.config import FITNESS_FIELDS, Config, to_dict
from jaxuw.config_rules import CHOICES, RULES
from jaxuw.params import (
    GAIN_NAMES,
    Actuators,
    Controller,
    Current,
    PDGains,
    Plant,
    Sensors,
    SimSettings,
    Task,
)
from jaxuw.settings import EvaluatorSettings, GASettings, GeneRange

#: (section, key) -> (unit, meaning). Sections are the TOML file's tables.
DOCS: dict[tuple[str, str], tuple[str, str]] = {
    # ------------------------------------------------------------------ [plant]
    ("plant", "m_dry"): (
        "kg",
        "dry mass of each link (one entry per link; the number of entries is the number of links)",
    ),
    ("plant", "length"): ("m", "length of each link (solid cylinder, centre of mass at l/2)"),
    ("plant", "radius"): ("m", "radius of each link's cylinder (volume π R² l)"),
    ("plant", "rho"): (
        "kg/m³",
        "water density; 0 gives the same arm in air (no added mass, buoyancy or drag)",
    ),
    ("plant", "g"): ("m/s²", "gravitational acceleration"),
    ("plant", "cd"): ("", "Morison drag coefficient C_d"),
    ("plant", "ca"): ("", "added-mass coefficient C_a: m_a = C_a ρ V (changes M only)"),
    ("plant", "inertia_factor"): (
        "",
        "link inertia about its centre I_c = inertia_factor · m l² (eq. 30: ¼; slender rod: 1/12)",
    ),
    ("plant", "net_weight"): (
        "",
        "gravity acts on m_dry − net_weight · ρV: 0 the dry weight (the paper's G), 1 the net weight",
    ),
    ("plant", "drag_area"): ("", "lumped drag's area: `projected` 2 R l or `disc` π R²"),
    ("plant", "drag_model"): (
        "",
        "`lumped` (the paper's, at each link's centre) or `strip` (strip theory along each link)",
    ),
    ("plant", "strip_points"): ("", 'Gauss–Legendre nodes per link for `drag_model = "strip"`'),
    ("plant", "model"): (
        "",
        "`auto`: the closed form of eqs. 30–31 for 2 links, the generic n-link model otherwise",
    ),
    # ------------------------------------------------------------------ [plant.current]
    ("plant.current", "base"): ("m/s", "current speed before the step, b"),
    ("plant.current", "step"): ("m/s", "height of the smooth step, s (the paper: 0.5 → 1.5 m/s)"),
    ("plant.current", "step_time"): ("s", "time of the step's midpoint, t_s"),
    ("plant.current", "steepness"): ("1/s", "steepness k of the logistic step 1/(1 + e^{k(t_s − t)})"),
    ("plant.current", "direction"): ("rad", "direction θ of the current, from +x"),
    ("plant.current", "oscillation_amplitude"): (
        "m/s",
        "amplitude a of an optional wave component a sin(ωt)",
    ),
    ("plant.current", "oscillation_frequency"): ("rad/s", "frequency ω of the wave component"),
    # ------------------------------------------------------------------ [task]
    ("task", "amplitude"): (
        "rad",
        "sine trajectory φ_d = offset + amplitude sin(frequency t + phase), per joint",
    ),
    ("task", "frequency"): ("rad/s", "frequency of each joint's sine"),
    ("task", "phase"): ("rad", "phase of each joint's sine (the paper: 3 sin 0.5t, 3 cos 0.5t)"),
    ("task", "offset"): ("rad", "offset of each joint's sine"),
    ("task", "phi0"): ("rad", "initial joint angles; absent: start on the trajectory, φ(0) = φ_d(0)"),
    ("task", "dphi0"): ("rad/s", "initial joint velocities"),
    ("task", "duration"): ("s", "simulated time (with waypoints: the last waypoint's time unless given)"),
    ("task", "eval_window"): (
        "s",
        "the fitness and the reported maxima are taken over [duration − eval_window, duration]",
    ),
    ("task", "trajectory"): (
        "",
        "`sine` (the paper's) or `waypoints` (a clamped C² cubic spline through waypoints)",
    ),
    ("task", "waypoints"): ("", "CSV file of waypoints, columns `t, phi1 … phin`, relative to the TOML file"),
    ("task", "waypoint_t"): (
        "s",
        "waypoint times, strictly increasing (written inline by a run; or use `waypoints`)",
    ),
    ("task", "waypoint_phi"): ("rad", "waypoint angles, one row per time and one column per joint"),
    # ------------------------------------------------------------------ [controller]
    ("controller", "kind"): (
        "",
        "`nn-do` (adaptive RBF network + disturbance observer, eq. 22) or `pd` (τ = −Kp e1 − Kv ė1)",
    ),
    ("controller", "n_nodes"): ("", "N, the number of RBF nodes (eq. 13)"),
    ("controller", "centres"): (
        "",
        "layout of the RBF centres: `diagonal` o_i = c_i (1, …, 1), `grid`, `halton` or `random`",
    ),
    ("controller", "centre_low"): ("", "lowest centre coordinate c_1"),
    ("controller", "centre_high"): ("", "highest centre coordinate c_N"),
    ("controller", "centre_seed"): ("", "seed of the `random` centres"),
    ("controller", "do_error"): (
        "",
        "reference of the DO error f̃_T in the fitness: `paper` (f_T of eq. 15) or `drag` (f_dis)",
    ),
    ("controller", "mc_offset"): ("kg·m²", "nominal inertia M_c = (mc_offset + mc_amplitude sin t) I"),
    ("controller", "mc_amplitude"): ("kg·m²", "amplitude of M_c's oscillation"),
    ("controller", "cc_offset"): (
        "kg·m²/s",
        "nominal Coriolis matrix C_c = (cc_offset + cc_amplitude cos t) I",
    ),
    ("controller", "cc_amplitude"): ("kg·m²/s", "amplitude of C_c's oscillation"),
    ("controller", "rate_hz"): (
        "Hz",
        "control rate: > 0 runs the digital controller every 1/rate_hz s; 0 the continuous-time one",
    ),
    ("controller", "delay_samples"): (
        "samples",
        "the torque computed at sample k is applied from sample k + delay_samples",
    ),
    # ------------------------------------------------------------------ [actuators], [sensors], [fitness]
    ("actuators", "tau_max"): (
        "N·m",
        "torque limit per joint, one entry per joint; absent: unlimited (digital loop only)",
    ),
    ("sensors", "position_noise"): ("rad", "standard deviation of the Gaussian noise on each sampled angle"),
    ("sensors", "velocity_noise"): (
        "rad/s",
        "standard deviation of the Gaussian noise on each sampled velocity",
    ),
    ("sensors", "encoder_counts"): (
        "counts/rev",
        "angles rounded to multiples of 2π/encoder_counts; 0: no quantisation",
    ),
    ("sensors", "seed"): ("", "seed of the sensor noise (the same seed gives the same noise, bit for bit)"),
    ("fitness", "effort_weight"): (
        "1/(N·m)",
        "adds effort_weight · Σ_j RMS(τ_j over the window) to the eq.-40 fitness",
    ),
    # ------------------------------------------------------------------ [sim]
    ("sim", "dt"): (
        "s",
        "the reference step: the `uniform` policy's, the stability fallback's and the gradient surrogate's",
    ),
    ("sim", "integrator"): ("", "the method at `dt`: `rk4`, `dp5`, `srk4`, `qsrk5`, `heun` or `euler`"),
    ("sim", "policy"): (
        "",
        "`multirate` (coarse steps, then fine steps over the window) or `uniform` (`integrator` at `dt`)",
    ),
    ("sim", "window_dt"): ("s", "multirate step from `switch_margin` before the window to the end"),
    ("sim", "window_integrator"): ("", "the method at `window_dt`"),
    ("sim", "coarse_dt"): ("s", "multirate step before that (a whole multiple of `window_dt` is used)"),
    ("sim", "coarse_integrator"): ("", "the method at `coarse_dt`"),
    ("sim", "switch_margin"): ("s", "time of fine steps before the evaluation window"),
    ("sim", "one_loop"): ("", "the multirate segments in one loop with a switched step (one compiled step)"),
    ("sim", "kernel"): ("", "`auto`: the fused 2-link kernel where it applies; `generic`: never"),
    ("sim", "stage_values"): (
        "",
        "`stored` or `recomputed`: whether the fused step keeps each stage's values",
    ),
    ("sim", "precision"): ("", "`float64` or `float32`"),
    ("sim", "max_speed"): (
        "rad/s",
        "divergence bound on \\|φ̇\\|: beyond it the run is marked diverged (fitness +inf)",
    ),
    ("sim", "record_every"): ("steps", "trace sampling: one sample every record_every · dt seconds"),
    ("sim", "plant_dt"): (
        "s",
        "digital loop: the plant's RK4 step between samples (ceil(T_s / plant_dt) steps per sample)",
    ),
    # ------------------------------------------------------------------ [gains], [pd_gains]
    ("gains", "K1"): ("1/s", "gain of the virtual control α = −K1 e1 + φ̇_d (eq. 8; design condition K1 > 0)"),
    ("gains", "K2"): ("", "gain of the velocity error e2 in the control law (eq. 22; K2 > 1)"),
    ("gains", "psi"): ("", "learning rate ψ of the adaptive law of the network weights (eq. 14; ψ > 0)"),
    ("gains", "gamma1"): (
        "",
        "leakage γ_j of joint j's weights in the adaptive law (eq. 14), one key per joint: gamma1 … gamman",
    ),
    ("gains", "mu"): ("", "width μ of the Gaussian RBF nodes (eq. 13; μ > 0)"),
    ("gains", "B"): ("", "gain B of the disturbance observer, Φ(e2) = B e2 (eqs. 18–20; B > 0)"),
    ("pd_gains", "Kp"): ("N·m/rad", "PD baseline's position gain"),
    ("pd_gains", "Kv"): ("N·m·s/rad", "PD baseline's velocity gain"),
    # ------------------------------------------------------------------ [ga]
    ("ga", "population"): ("", "chromosomes per generation"),
    ("ga", "generations"): ("", "evaluated populations, the first being the random one"),
    ("ga", "mutation"): ("", "per-chromosome probability of flipping one random bit"),
    ("ga", "crossover"): ("", "probability that a selected pair is crossed (the paper always crosses)"),
    ("ga", "tournament"): ("", "members drawn without replacement for each of the two tournaments"),
    ("ga", "bits"): ("", "bits per gene: integer genes v ∈ [0, 2^bits − 1]"),
    ("ga", "gamma_scale"): ("", "γ_j = v · gamma_scale (1/512)"),
    ("ga", "elitism"): ("", "carry the best chromosome so far unchanged into every new population"),
    ("ga", "seed"): ("", "seed of the GA's random generator: one seed fixes the whole run"),
    # ------------------------------------------------------------------ [ga.genes.NAME]
    ("ga.genes.NAME", "low"): ("gain's unit", "lowest value of the gain NAME's search range (inclusive)"),
    ("ga.genes.NAME", "high"): ("gain's unit", "highest value of the range (inclusive)"),
    ("ga.genes.NAME", "scale"): ("", "`linear` (evenly spaced levels) or `log` (geometric; needs low > 0)"),
    ("ga.genes.NAME", "bits"): ("", "bits of this gene (2^bits levels); absent: `ga.bits`"),
    # ------------------------------------------------------------------ [evaluator]
    ("evaluator", "devices"): ("", "local devices a population is sharded over; 0: all"),
    ("evaluator", "adaptive_batch"): (
        "",
        "evaluate a generation's few new chromosomes on a smaller compiled batch",
    ),
    ("evaluator", "call_sizes"): (
        "",
        "compiled batch sizes: `split` (2, 3, 4 per device), `powers` (devices · 2^k) or `auto`",
    ),
    ("evaluator", "cache_max_mb"): (
        "MB",
        "size limit of the compile cache's folder (LRU); 0: `$JAXUW_CACHE_MAX_MB`, else 2048",
    ),
}

#: What each table is, in the page's order.
TABLES = {
    "plant": "The arm: links, water and drag (docs/MODEL.md §1).",
    "plant.current": "The water current v_w(t): the paper's smooth step from 0.5 to 1.5 m/s near t = 34 s.",
    "task": "The tracking task and the evaluation window (docs/MODEL.md §2).",
    "controller": "The controller (docs/MODEL.md §3) and its sample rate (§7).",
    "actuators": "The joints' torque limits (digital loop, docs/MODEL.md §7).",
    "sensors": "Quantisation and noise of the sampled angles and velocities (digital loop).",
    "fitness": "Terms added to the paper's eq.-40 fitness.",
    "sim": "The numerical integration (step sizes, methods, precision).",
    "gains": "The NN-DO gains that `jaxuw simulate` runs (default: the paper's GA gains).",
    "pd_gains": "The PD baseline's gains.",
    "ga": "The Gray-coded genetic algorithm (docs/MODEL.md §5).",
    "ga.genes.NAME": "An optional search range for the gain NAME (K1, K2, psi, gamma1 …, mu, B); one table per gain.",
    "evaluator": "How a batch is spread over the machine: changes the time, never a number.",
}

#: Keys of a table that are not fields of its parameter type (read by the loader, documented above).
TOML_ONLY = {("task", "waypoints")}

#: Fields of the parameter types that are not keys of their table (another table, or derived).
NOT_KEYS = {
    ("plant", "current"),  # [plant.current]
    ("task", "spline"),  # derived from the waypoints
    ("task", "effort_weight"),  # [fitness]
    ("controller", "actuators"),  # [actuators]
    ("controller", "sensors"),  # [sensors]
    ("ga", "genes"),  # [ga.genes.NAME]
}


def _types() -> dict[str, type]:
    """Each table's parameter type."""
    return {
        "plant": Plant,
        "plant.current": Current,
        "task": Task,
        "controller": Controller,
        "actuators": Actuators,
        "sensors": Sensors,
        "sim": SimSettings,
        "pd_gains": PDGains,
        "ga": GASettings,
        "ga.genes.NAME": GeneRange,
        "evaluator": EvaluatorSettings,
    }


def schema_keys() -> set[tuple[str, str]]:
    """Every (table, key) the schema has: the fields of each parameter type, the gains and [fitness]."""
    keys = set(TOML_ONLY)
    for table, cls in _types().items():
        names = cls._fields if hasattr(cls, "_fields") else [f.name for f in dataclasses.fields(cls)]
        keys |= {(table, n) for n in names if (table, n) not in NOT_KEYS}
    # one row for every gamma_j: gamma1 stands for gamma1 … gamman
    keys |= {("gains", k) for k in GAIN_NAMES if not (k.startswith("gamma") and k != "gamma1")}
    keys |= {("fitness", k) for k in FITNESS_FIELDS}
    return keys


def _type_text(table: str, key: str) -> str:
    ann = {}
    cls = _types().get(table)
    if cls is not None and dataclasses.is_dataclass(cls):
        ann = {f.name: str(f.type) for f in dataclasses.fields(cls)}
    t = ann.get(key, "float")
    if (table, key) in CHOICES:
        return "string"
    if key == "waypoint_phi":
        return "list of lists of numbers"
    if key == "waypoints":
        return "string (file)"
    if t.startswith("Vec"):
        return "list of numbers, one per link"
    return {"float": "number", "int": "integer", "str": "string", "bool": "boolean"}.get(t.split(" |")[0], t)


def _default_text(defaults: dict, table: str, key: str) -> str:
    d = defaults
    for part in table.split("."):
        d = d.get(part, {}) if isinstance(d, dict) else {}
    if table == "ga.genes.NAME":
        d = {f.name: f.default for f in dataclasses.fields(GeneRange)}
        if key in ("low", "high"):
            return "required"
    if key == "gamma1":
        return f"`{defaults['gains']['gamma1']}`, `{defaults['gains']['gamma2']}`"
    if key not in d or d[key] is None or d[key] is dataclasses.MISSING:
        return "absent"
    v = d[key]
    if isinstance(v, bool):
        v = str(v).lower()
    elif isinstance(v, str):
        v = f'"{v}"'
    return f"`{v}`"


def _allowed_text(table: str, key: str) -> str:
    if (table, key) in CHOICES:
        return ", ".join(f"`{c}`" for c in CHOICES[(table, key)])
    section = table.split(".")[0] if table != "ga.genes.NAME" else table
    if (section, key) in RULES:
        return RULES[(section, key)][1]
    if table == "ga.genes.NAME" and key == "bits":
        return "an integer in [2, 30]"
    if table == "ga.genes.NAME" and key in ("low", "high"):
        return "finite, low < high"
    if _type_text(table, key) == "boolean":
        return "`true`, `false`"
    if key in ("K1", "psi", "gamma1", "B"):
        return "finite (> 0 by the design conditions; others warn)"
    if key == "K2":
        return "finite (> 1 by the design conditions; others warn)"
    if key in ("waypoints",):
        return "an existing CSV file"
    return "finite"


def reference_markdown() -> str:
    """The configuration reference page (Markdown)."""
    defaults = to_dict(Config())
    keys = schema_keys()
    lines = [
        "# Configuration reference",
        "",
        "<!-- generated by `python -m jaxuw.config_doc docs/reference/configuration.md`; do not edit -->",
        "",
        "Every key of a configuration file (`jaxuw tune --config FILE`, `jaxuw simulate --config FILE`) and of",
        "`--set TABLE.KEY=VALUE`, by table. A key left out keeps its default, which is the paper's system;",
        "an unknown key, a wrong type or a value outside its range is one error line naming the key, exit",
        "code 2. `[actuators]`, `[sensors]` and `[fitness]` act only where their text says; a run directory's",
        "`config.toml` holds every key with the value the run used. The guide's",
        "[configuration page](../guide/configuration.md) shows whole files.",
        "",
    ]
    for table, what in TABLES.items():
        lines += [f"## `[{table}]`", "", what, "", "| key | type | default | unit | allowed | meaning |"]
        lines += ["|---|---|---|---|---|---|"]
        for (t, key), (unit, meaning) in DOCS.items():
            if t != table or (t, key) not in keys:
                continue
            row = [
                f"`{key}`",
                _type_text(t, key),
                _default_text(defaults, t, key),
                unit,
                _allowed_text(t, key),
                meaning,
            ]
            lines.append("| " + " | ".join(row) + " |")
        lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    text = reference_markdown()
    if not argv:
        sys.stdout.write(text)
        return 0
    with open(argv[0], "w", encoding="utf-8") as f:
        f.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

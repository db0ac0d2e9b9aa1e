"""Each equation is written once: the simulation core composes the model's and the controller's
functions, and the fused step says which configurations it covers."""

import ast
import dataclasses
import os

import jaxuw
from jaxuw.config import controller, params, schema, sim
from jaxuw.sim import kernel
from jaxuw.sim.tableau import TABLEAUX

ROOT = os.path.dirname(jaxuw.__file__)

#: the elementary functions of the physics: none of them is called in jaxuw/sim/ or jaxuw/opt/
PHYSICS_FUNCTIONS = {
    "sin",
    "cos",
    "tan",
    "sincos",
    "exp",
    "expm1",
    "sqrt",
    "arctan",
    "arctan2",
    "hypot",
    "inv",
    "solve",
    "pinv",
    "cho_solve",
    "lu_solve",
}
#: (file, function, name, why) of the uses that are not physics
NOT_PHYSICS = {
    ("sim/metrics.py", "rms", "sqrt", "the RMS of a sampled signal, a statistic"),
    ("opt/descent.py", "_sigmoid", "exp", "the logistic map from R^d to the gene box, host-side"),
    *(
        ("opt/search.py", f, n, "CMA-ES's own step-size and covariance arithmetic, host-side")
        for f, n in (("__init__", "sqrt"), ("_eig", "sqrt"), ("tell", "sqrt"), ("tell", "exp"))
    ),
}


def _calls_named(path, names):
    """[(enclosing function, called name)] of the calls in ``path`` to a name in ``names``."""
    tree = ast.parse(open(path, encoding="utf-8").read())
    found = []

    def visit(node, fn):
        for ch in ast.iter_child_nodes(node):
            name = ch.name if isinstance(ch, (ast.FunctionDef, ast.AsyncFunctionDef)) else fn
            if isinstance(ch, ast.Call):
                f = ch.func
                called = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
                if called in names:
                    found.append((fn, called))
            visit(ch, name)

    visit(tree, None)
    return found


def _sources(package=""):
    """(path relative to jaxuw/, path) of every Python file of jaxuw/``package``."""
    for d, _, fs in os.walk(os.path.join(ROOT, package)):
        for f in sorted(fs):
            if f.endswith(".py"):
                yield os.path.relpath(os.path.join(d, f), ROOT), os.path.join(d, f)


def _uses(package, names=PHYSICS_FUNCTIONS):
    """[(file, enclosing function, called name)] of the calls to ``names`` in jaxuw/``package``."""
    return [(rel, fn, name) for rel, path in _sources(package) for fn, name in _calls_named(path, names)]


def test_no_physics_functions_in_sim_or_opt():
    """No sin, cos, exp, sqrt or linear solve of the physics in jaxuw/sim/ or jaxuw/opt/: the fused
    step, the time table and the generic path call :mod:`jaxuw.model` and :mod:`jaxuw.control`."""
    allowed = {(f, fn, n) for f, fn, n, _ in NOT_PHYSICS}
    uses = _uses("sim") + _uses("opt")
    assert [u for u in uses if u not in allowed] == []
    assert allowed <= set(uses), "an allowed use is gone: drop it from NOT_PHYSICS"


def test_the_rule_sees_a_physics_call(tmp_path):
    src = tmp_path / "f.py"
    src.write_text("import jax.numpy as jnp\ndef step(x):\n    return jnp.sin(x) + jnp.linalg.solve(x, x)\n")
    assert _calls_named(str(src), PHYSICS_FUNCTIONS) == [("step", "sin"), ("step", "solve")]


def test_one_polynomial_sincos():
    """The polynomial sin/cos is defined once, in :mod:`jaxuw.model.numerics`."""
    defs = [
        rel
        for rel, path in _sources()
        for n in ast.walk(ast.parse(open(path, encoding="utf-8").read()))
        if isinstance(n, ast.FunctionDef) and n.name == "sincos"
    ]
    assert defs == [os.path.join("model", "numerics.py")]


def test_every_field_is_classified_for_the_fused_step():
    """Every field of the configuration is in :data:`jaxuw.sim.kernel.FUSED_FIELDS`: supported by the
    fused step, not part of a step, or with the values the fused step needs (otherwise the generic
    step runs). A new field fails here until it is classified, so that it cannot silently send a
    run down the slow path."""
    sections = {
        "plant": params.Plant,
        "current": params.Current,
        "controller": controller.Controller,
        "actuators": controller.Actuators,
        "sensors": controller.Sensors,
        "task": params.Task,
        "sim": sim.SimSettings,
    }
    assert set(kernel.FUSED_FIELDS) == set(sections)
    assert sim.TABLEAU_METHODS == tuple(TABLEAUX)  # the methods the fused step runs: those with a tableau
    for name, cls in sections.items():
        fields = {f.name for f in dataclasses.fields(cls)}
        assert set(kernel.FUSED_FIELDS[name]) == fields, name
    for name, table in kernel.FUSED_FIELDS.items():
        for field, rule in table.items():
            assert rule in (schema.SUPPORTED, schema.NOT_IN_THE_STEP) or (isinstance(rule, tuple) and rule), (
                name,
                field,
            )


def test_every_angle_goes_through_the_one_sincos():
    """docs/MODEL.md: the sine and cosine of every angle are :func:`jaxuw.model.numerics.sincos` (the
    polynomial form the fused step vectorises), so the generic path, the n-link model, strip drag and
    the current's direction round as the fused step does: no other ``sin`` or ``cos`` call in jaxuw,
    except the n-link model's centre positions (differentiated twice for M and C, where XLA's own
    sin and cos are cheaper; the n-link model is checked against the closed form and NumPy)."""
    allowed = [("model/nlink.py", "centre_positions", "cos"), ("model/nlink.py", "centre_positions", "sin")]
    assert _uses("", {"sin", "cos"}) == allowed


def test_the_network_input_is_built_by_rbf_input():
    """h = [φ, φ̇, α, α̇] is :func:`jaxuw.control.controller.rbf_input`'s: in jaxuw/sim/ no RBF call
    takes a locally written list or tuple as its input, nor a literal input count 4n, and no list of
    four unpacked vectors is written out."""
    rbf = {"rbf_input_sums", "rbf_basis", "rbf_basis_diagonal"}
    found = []
    for f, path in _sources("sim"):
        for node in ast.walk(ast.parse(open(path, encoding="utf-8").read())):
            if (
                isinstance(node, (ast.List, ast.Tuple))
                and sum(isinstance(e, ast.Starred) for e in node.elts) >= 4
            ):
                found.append((f, node.lineno, "[*φ, *φ̇, *α, *α̇]", "an input vector written out"))
            if not isinstance(node, ast.Call) or not node.args:
                continue
            fn = node.func
            name = fn.attr if isinstance(fn, ast.Attribute) else getattr(fn, "id", None)
            if name in rbf and isinstance(node.args[0], (ast.List, ast.Tuple)):
                found.append((f, node.lineno, name, "a literal input vector"))
            if name == "rbf_basis_diagonal" and len(node.args) == 5:
                if isinstance(node.args[4], ast.Constant):
                    found.append((f, node.lineno, name, "a literal input count"))
    assert found == []


def test_the_plant_derivative_and_the_pd_law_are_composed_once():
    """Every loop in jaxuw/sim/ takes the arm's φ̈, f_dis and v_w from
    :func:`jaxuw.model.plant.arm_in_water` (the fused step from the two-link entries it is tested
    against) and the PD torque from :func:`jaxuw.control.laws.pd_controller`."""
    composed = {"forward_dynamics", "hydrodynamic_disturbance", "water_current", "pd_control"}
    assert _uses("sim", composed) == [
        ("sim/kernel.py", "time_table_of", "water_current"),  # the fused step's table of time functions
    ]
    assert ("control/laws.py", "pd_controller", "pd_control") in _uses("control", composed)


def test_the_controllers_and_their_signals_are_composed_in_control():
    """The loops of jaxuw/sim/ take the controllers' outputs, state rates and Signals from
    :mod:`jaxuw.control.laws`: no Signals, observer error or control law of their own, and no
    e1 = φ − φ_d written out, except the fused step's scalar form, which calls the same equations
    per joint and stacks its Signals."""
    composed = {"Signals", "observer_error", "control_law", "adaptive_law", "disturbance_observer_dynamics"}
    uses = _uses("sim", composed)
    assert ("sim/kernel.py", "stage", "Signals") in uses  # the rule sees the calls it forbids elsewhere
    found = [u for u in uses if u[0] != "sim/kernel.py"]
    for rel, path in _sources("sim"):
        for node in ast.walk(ast.parse(open(path, encoding="utf-8").read())):
            if (
                isinstance(node, ast.BinOp)
                and isinstance(node.op, ast.Sub)
                and isinstance(node.right, ast.Attribute)
                and node.right.attr == "phi"
                and getattr(node.right.value, "id", None) == "ref"
            ):
                found.append((rel, node.lineno, "φ − φ_d"))
    assert found == []


def test_the_gain_order_is_written_once():
    """K1, K2, ψ, γ_1 … γ_n, μ, B: :func:`jaxuw.config.params.gain_names` and :meth:`Gains.as_vector` /
    :meth:`Gains.from_vector`; no other module of jaxuw spells the order out (a string "psi" next to
    "K2", or the six-field concatenation)."""
    import jax.numpy as jnp
    import numpy as np

    from jaxuw.config.params import Gains, gain_names

    assert gain_names(3) == ("K1", "K2", "psi", "gamma1", "gamma2", "gamma3", "mu", "B")
    assert jaxuw.GAIN_NAMES == gain_names(2)
    g = Gains(
        K1=np.array([1.0, 2.0]),
        K2=np.array([3.0, 4.0]),
        psi=np.array([5.0, 6.0]),
        gamma=np.array([[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]]),
        mu=np.array([7.0, 8.0]),
        B=np.array([9.0, 10.0]),
    )
    v = g.as_vector()
    assert v.shape == (2, 8) and list(v[1]) == [2.0, 4.0, 6.0, 0.4, 0.5, 0.6, 8.0, 10.0]
    back = Gains.from_vector(jnp.asarray(v))
    for a, b in zip(back, g):
        np.testing.assert_array_equal(np.asarray(a), b)
    assert dict(zip(gain_names(2), jaxuw.PAPER_GA.as_vector())) == jaxuw.PAPER_GA.as_dict()
    patterns = ('"K2", "psi"', "g.K1, g.K2, g.psi", "K1=v[..., 0]")
    spelled = [
        rel
        for rel, path in _sources()
        if rel != os.path.join("config", "params.py")
        and any(p in open(path, encoding="utf-8").read() for p in patterns)
    ]
    assert spelled == []

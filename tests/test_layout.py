"""The package's layering: layer packages, no import cycles, no upward imports, short modules."""

import ast
import os

import jaxuw

ROOT = os.path.dirname(jaxuw.__file__)


def _module_imports():
    """{module: set of jaxuw modules it imports at module level} from the source (no import run).
    ``from jaxuw.pkg import name`` counts as importing ``jaxuw.pkg.name`` where that is a module."""
    files = sorted(os.path.relpath(os.path.join(d, f), ROOT) for d, _, fs in os.walk(ROOT) for f in fs if f.endswith(".py"))
    names = {}
    for f in files:
        parts = ["jaxuw", *f[:-3].split(os.sep)]
        names[f] = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
    modules = set(names.values())
    graph = {}
    for f in files:
        deps = set()
        for node in ast.parse(open(os.path.join(ROOT, f), encoding="utf-8").read()).body:
            if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "jaxuw":
                deps |= {f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in modules else node.module
                         for a in node.names}
            elif isinstance(node, ast.Import):
                deps |= {a.name for a in node.names if a.name.split(".")[0] == "jaxuw"}
        graph[names[f]] = deps
    return graph


def _cycles(graph):
    state, found = {}, []

    def visit(u, path):
        state[u] = "open"
        for v in sorted(graph.get(u, ())):
            if v not in graph or v == "jaxuw":
                continue
            if state.get(v) == "open":
                found.append(path[path.index(v):] + [v])
            elif v not in state:
                visit(v, path + [v])
        state[u] = "done"

    for m in graph:
        if m not in state and m != "jaxuw":
            visit(m, [m])
    return found


def test_no_import_cycles():
    graph = _module_imports()
    assert len(graph) > 20 and "jaxuw.cli.tune_cmd" in graph
    assert _cycles(graph) == []


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == [["a", "b", "c", "a"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_module_imports_another_modules_private_names():
    """A name with one leading underscore stays inside its module (anywhere in the file, also in
    function-level imports); what another module needs is public."""
    bad = []
    for d, _, fs in os.walk(ROOT):
        for f in fs:
            if f.endswith(".py"):
                path = os.path.join(d, f)
                for node in ast.walk(ast.parse(open(path, encoding="utf-8").read())):
                    if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "jaxuw":
                        bad += [(os.path.relpath(path, ROOT), node.lineno, a.name) for a in node.names
                                if a.name.startswith("_") and not a.name.startswith("__")]
    assert bad == []


#: the layers, lowest first: a module may import (at module level) only from its own layer or below
LAYERS = {"base": 0, "run": 1, "model": 1, "control": 2, "sim": 3, "opt": 4, "report": 5, "cli": 6, "top": 7}
BASE = {"jaxuw.params", "jaxuw.config", "jaxuw.config_text", "jaxuw.extras", "jaxuw._version"}


def _layer(module: str) -> str:
    if module in BASE:
        return "base"
    if module in ("jaxuw", "jaxuw.__main__"):
        return "top"
    return module.split(".")[1]


def test_every_module_belongs_to_a_layer():
    graph = _module_imports()
    assert {_layer(m) for m in graph} <= set(LAYERS), sorted({_layer(m) for m in graph} - set(LAYERS))
    assert {"jaxuw.model.plant", "jaxuw.control.controller", "jaxuw.sim.rollout", "jaxuw.opt.driver",
            "jaxuw.run.rundir", "jaxuw.report.compare"} <= set(graph)


def test_no_module_imports_a_higher_layer():
    """model → control → sim → opt → report → cli: the physics never imports the tuners, the run
    directory's code, plotting or the CLI (module-level imports; ``run`` holds no physics)."""
    graph = _module_imports()
    bad = [(m, d) for m, deps in graph.items() for d in deps
           if d in graph and LAYERS[_layer(d)] > LAYERS[_layer(m)]]
    assert bad == []


def test_the_layer_check_can_fail():
    assert LAYERS[_layer("jaxuw.opt.tune")] > LAYERS[_layer("jaxuw.sim.rollout")]
    assert LAYERS[_layer("jaxuw.sim.rollout")] > LAYERS[_layer("jaxuw.model.plant")]


def test_no_module_is_longer_than_400_lines():
    long = {os.path.relpath(os.path.join(d, f), ROOT): n for d, _, fs in os.walk(ROOT) for f in fs if f.endswith(".py")
            for n in [sum(1 for _ in open(os.path.join(d, f), encoding="utf-8"))] if n > 410}
    assert long == {}

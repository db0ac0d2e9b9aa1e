"""The package's layering: no import cycles, and the simulator core imports no CLI or plotting."""

import ast
import os

import jaxuw

ROOT = os.path.dirname(jaxuw.__file__)
#: modules of the simulator core (physics, controller, integration, GA operators)
CORE = ("params", "plant", "nlink", "task", "controller", "closed_loop", "kernel", "rollout", "ga", "gradient")


def _module_imports():
    """{module: set of jaxuw modules it imports at module level} from the source (no import run)."""
    graph = {}
    files = sorted(os.path.relpath(os.path.join(d, f), ROOT) for d, _, fs in os.walk(ROOT) for f in fs if f.endswith(".py"))
    for f in files:
        parts = ["jaxuw", *f[:-3].split(os.sep)]
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        deps = set()
        for node in ast.parse(open(os.path.join(ROOT, f), encoding="utf-8").read()).body:
            if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "jaxuw":
                deps |= {f"jaxuw.{a.name}" for a in node.names} if node.module == "jaxuw" else {node.module}
            elif isinstance(node, ast.Import):
                deps |= {a.name for a in node.names if a.name.split(".")[0] == "jaxuw"}
        graph[name] = deps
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


def test_core_modules_import_no_cli_plotting_or_orchestration():
    graph = _module_imports()
    banned = {"jaxuw.cli", "jaxuw.plotting", "jaxuw.compare", "jaxuw.tune", "jaxuw.seeds", "jaxuw.tuners"}
    for m in CORE:
        assert not graph[f"jaxuw.{m}"] & banned, (m, graph[f"jaxuw.{m}"] & banned)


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

"""The package's layering: layer packages, no import cycles, no upward imports, short modules."""

import ast
import os
import sys

import jaxuw

ROOT = os.path.dirname(jaxuw.__file__)


#: function-level imports that are legitimate (every other import belongs at the top of its module):
#: (importing module or package prefix, imported module prefix, why)
DEFERRED_OK = (
    ("jaxuw.cli", "", "the CLI sets XLA's options before the modules that use JAX, and keeps --help fast"),
    ("jaxuw.run.xla_setup", "jax", "it configures XLA before JAX's backend starts"),
    ("jaxuw.run.compile_cache", "jax", "process set-up, before JAX's backend starts"),
    ("jaxuw.run.compile_cache", "numpy", "process set-up, before JAX's backend starts"),
    ("jaxuw.run.compile_cache", "jaxlib", "process set-up, before JAX's backend starts"),
    ("jaxuw.run.distributed", "jax", "process set-up, before JAX's backend starts"),
    ("", "tqdm", "optional dependency"),
    ("", "matplotlib", "optional dependency (the plots extra)"),
    ("", "jaxuw.report.plotting", "imports matplotlib, an optional dependency"),
    ("", "optax", "optional dependency (the tuners extra)"),
)
STDLIB = set(sys.stdlib_module_names)


def _files():
    files = sorted(
        os.path.relpath(os.path.join(d, f), ROOT)
        for d, _, fs in os.walk(ROOT)
        for f in fs
        if f.endswith(".py")
    )
    names = {}
    for f in files:
        parts = ["jaxuw", *f[:-3].split(os.sep)]
        names[f] = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
    return names


def _imports(tree):
    """(line, imported module, [names], at module level?) for every import statement of ``tree``,
    the ones inside functions (and methods, lambdas' enclosing functions) included."""
    found = []

    def visit(node, deferred):
        for ch in ast.iter_child_nodes(node):
            inner = deferred or isinstance(ch, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if isinstance(ch, ast.ImportFrom) and ch.module and not ch.level:
                found.append((ch.lineno, ch.module, [a.name for a in ch.names], not deferred))
            elif isinstance(ch, ast.Import):
                found.extend((ch.lineno, a.name, [], not deferred) for a in ch.names)
            visit(ch, inner)

    visit(tree, False)
    return found


def _module_imports(module_level_only=False):
    """{module: set of jaxuw modules it imports} from the source (no import run), function-level
    imports included. ``from jaxuw.pkg import name`` counts as importing ``jaxuw.pkg.name`` where
    that is a module."""
    names = _files()
    modules = set(names.values())
    graph = {}
    for f, mod in names.items():
        deps = set()
        for _, imported, alias, top in _imports(
            ast.parse(open(os.path.join(ROOT, f), encoding="utf-8").read())
        ):
            if imported.split(".")[0] != "jaxuw" or (module_level_only and not top):
                continue
            subs = {f"{imported}.{a}" for a in alias if f"{imported}.{a}" in modules}
            deps |= subs if subs and len(subs) == len(alias) else subs | {imported}
        graph[mod] = deps
    return graph


def _deferred_imports():
    """[(module, line, imported module)] of the function-level imports outside :data:`DEFERRED_OK`."""
    bad = []
    for f, mod in _files().items():
        for line, imported, alias, top in _imports(
            ast.parse(open(os.path.join(ROOT, f), encoding="utf-8").read())
        ):
            if top or imported.split(".")[0] in STDLIB:
                continue
            for target in [f"{imported}.{a}" for a in alias] or [
                imported
            ]:  # from pkg import module: the module
                if not any(
                    (imported == i or target == i or target.startswith(i + ".") or not i)
                    for m, i, _ in DEFERRED_OK
                    if not m or mod == m or mod.startswith(m + ".")
                ):
                    bad.append((mod, line, target))
    return bad


def _cycles(graph):
    state, found = {}, []

    def visit(u, path):
        state[u] = "open"
        for v in sorted(graph.get(u, ())):
            if v not in graph or v == "jaxuw":
                continue
            if state.get(v) == "open":
                found.append(path[path.index(v) :] + [v])
            elif v not in state:
                visit(v, path + [v])
        state[u] = "done"

    for m in graph:
        if m not in state and m != "jaxuw":
            visit(m, [m])
    return found


def test_no_import_cycles():
    """No cycle among jaxuw's modules, counting every import (function-level ones too)."""
    graph = _module_imports()
    assert len(graph) > 20 and "jaxuw.cli.tune_cmd" in graph
    assert _cycles(graph) == []


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == [["a", "b", "c", "a"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_the_import_walk_sees_function_level_imports():
    """A cycle hidden in a function-level import is found: the walk reads imports inside functions
    and methods, and the cycle finder then reports it."""
    src = (
        "from jaxuw.config.params import Plant\n"
        "def f():\n    from jaxuw.model import nlink\n    return nlink\n"
        "class A:\n    def g(self):\n        import jaxuw.sim.rollout\n"
    )
    found = _imports(ast.parse(src))
    assert [(m, top) for _, m, _, top in found] == [
        ("jaxuw.config.params", True),
        ("jaxuw.model", False),
        ("jaxuw.sim.rollout", False),
    ]
    graph = {"jaxuw.model.plant": {"jaxuw.model.nlink"}, "jaxuw.model.nlink": {"jaxuw.model.plant"}}
    assert _cycles(graph) == [["jaxuw.model.plant", "jaxuw.model.nlink", "jaxuw.model.plant"]]


def test_function_level_imports_are_only_the_allowed_ones():
    """An import inside a function is either of the standard library or one of :data:`DEFERRED_OK`
    (optional dependencies; the CLI and the process set-up, which must run before JAX starts);
    everything else is imported at the top of its module, where the layer checks see it."""
    assert _deferred_imports() == []


def test_no_module_imports_another_modules_private_names():
    """A name with one leading underscore stays inside its module (anywhere in the file, also in
    function-level imports); what another module needs is public."""
    bad = []
    for d, _, fs in os.walk(ROOT):
        for f in fs:
            if f.endswith(".py"):
                path = os.path.join(d, f)
                for node in ast.walk(ast.parse(open(path, encoding="utf-8").read())):
                    if (
                        isinstance(node, ast.ImportFrom)
                        and node.module
                        and node.module.split(".")[0] == "jaxuw"
                    ):
                        bad += [
                            (os.path.relpath(path, ROOT), node.lineno, a.name)
                            for a in node.names
                            if a.name.startswith("_") and not a.name.startswith("__")
                        ]
    assert bad == []


#: the layers, lowest first: a module may import (at module level) only from its own layer or below
LAYERS = {
    "base": 0,
    "config": 0,
    "run": 1,
    "model": 1,
    "control": 2,
    "sim": 3,
    "opt": 4,
    "report": 5,
    "cli": 6,
    "top": 7,
}
BASE = {"jaxuw.extras", "jaxuw._version"}


def _layer(module: str) -> str:
    if module in BASE:
        return "base"
    if module in ("jaxuw", "jaxuw.__main__"):
        return "top"
    return module.split(".")[1]


def test_every_module_belongs_to_a_layer():
    graph = _module_imports()
    assert {_layer(m) for m in graph} <= set(LAYERS), sorted({_layer(m) for m in graph} - set(LAYERS))
    assert {
        "jaxuw.model.plant",
        "jaxuw.control.controller",
        "jaxuw.sim.rollout",
        "jaxuw.opt.driver",
        "jaxuw.run.rundir",
        "jaxuw.report.compare",
    } <= set(graph)


def test_no_module_imports_a_higher_layer():
    """model → control → sim → opt → report → cli: the physics never imports the tuners, the run
    directory's code, plotting or the CLI (every import, function-level ones too; ``run`` holds no
    physics)."""
    graph = _module_imports()
    bad = [
        (m, d)
        for m, deps in graph.items()
        for d in deps
        if d in graph and LAYERS[_layer(d)] > LAYERS[_layer(m)]
    ]
    assert bad == []


def test_the_layer_check_can_fail():
    assert LAYERS[_layer("jaxuw.opt.tune")] > LAYERS[_layer("jaxuw.sim.rollout")]
    assert LAYERS[_layer("jaxuw.sim.rollout")] > LAYERS[_layer("jaxuw.model.plant")]


def test_no_module_is_longer_than_400_lines():
    """At most 400 lines that are not blank (the formatter's blank lines between definitions do not count)."""
    long = {
        os.path.relpath(os.path.join(d, f), ROOT): n
        for d, _, fs in os.walk(ROOT)
        for f in fs
        if f.endswith(".py")
        for n in [sum(1 for line in open(os.path.join(d, f), encoding="utf-8") if line.strip())]
        if n > 400
    }
    assert long == {}

"""The import structure of the framework: no cycle, a pure core, a cheap ``import uvservo``.

Every ``import`` of every module under ``framework/uvservo`` is read from its
source (those inside functions and classes included) and turned into an edge
of a graph of framework modules. Importing ``uvservo.a.b`` runs the package
``uvservo.a`` first, so it is an edge to both; the root package ``uvservo``
itself is left out as a target: it imports nothing when imported (its
public names are looked up lazily), and every module would otherwise reach
it. The layer rules of ``docs/architecture.md`` are checked on the same
graph, together with the third-party packages each module imports.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "framework" / "uvservo"

#: the pure core and what it may never import, directly or through a function-level import
PURE = ("uvservo.math", "uvservo.geometry", "uvservo.estimation")
FORBIDDEN_IN_PURE = ("uvservo.config", "uvservo.interfaces", "uvservo.registry", "uvservo.kinds", "pydantic")
#: Lookups kept while callers outside the pure core move to the config layer: ``module -> target`` imported
#: only inside the module's ``__getattr__`` for one old name: math.goals.random_goals (now
#: uvservo.config.random_goals). Delete an entry, and its ``__getattr__``, once nothing imports the old name.
TRANSITIONAL = {
    "uvservo.math.goals": "uvservo.config.goals",
}
#: the layers of docs/architecture.md, lowest first: a module imports only modules of lower layers and of
#: its own top-level package (``uvservo.x`` or ``uvservo.x.*``)
LAYERS = (
    ("uvservo.errors", "uvservo.exits"),
    ("uvservo.math",),
    ("uvservo.geometry", "uvservo.estimation"),
    ("uvservo.component",),
    ("uvservo.interfaces",),
    ("uvservo.kinds",),
    ("uvservo.registry", "uvservo.config"),
    ("uvservo.record", "uvservo.output"),
    ("uvservo.images", "uvservo.plotting", "uvservo.video"),
    ("uvservo.servo",),
    ("uvservo.sim", "uvservo.teaching"),
    ("uvservo.pipeline",),
    ("uvservo.study", "uvservo.testing"),
    ("uvservo.hardware_commands",),
    ("uvservo.cli",),
)
#: packages a package never imports although its layer is above them (docs/architecture.md): the studies
#: run configs through ``uvservo.pipeline`` and read what its records give, never the loop or the
#: simulation themselves
NEVER = {"uvservo.study": ("uvservo.sim", "uvservo.servo")}
#: the harness and the commands, which use the rest of the framework through its public names only
PUBLIC_ONLY = (
    "uvservo.study", "uvservo.hardware_commands", "uvservo.cli",
)
#: the bottom of the component layer: it imports no uvservo module but the errors
BOTTOM = {"uvservo.component": {"uvservo.errors"}}


def _module_name(path: Path, package: Path) -> str:
    rel = path.relative_to(package.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def framework_modules(package: Path = PACKAGE) -> dict[str, Path]:
    """Dotted module name -> source file, for every module of the package."""
    return {_module_name(p, package): p for p in sorted(package.rglob("*.py")) if "__pycache__" not in p.parts}


def _resolve(module: str, is_package: bool, level: int, target: str | None) -> str:
    if level == 0:
        return target or ""
    base = module.split(".")
    if not is_package:
        base = base[:-1]
    if level > 1:
        base = base[: len(base) - (level - 1)]
    return ".".join(base + ([target] if target else []))


def imports_of(module: str, path: Path, known: set[str]) -> tuple[set[str], set[str]]:
    """``(framework modules, top-level third-party names)`` that ``module`` imports anywhere in its source.

    A framework import ``uvservo.a.b`` counts as importing ``uvservo.a.b`` and
    the package ``uvservo.a``; ``from uvservo.a import b`` also counts
    ``uvservo.a.b`` when that is a module. The packages that hold ``module``
    itself are not counted (they are initialised before it runs). Imports under ``if TYPE_CHECKING:``
    never run and are left out.
    """
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    skipped: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skipped.update(id(n) for stmt in node.body for n in ast.walk(stmt))
    is_package = path.name == "__init__.py"
    targets: set[str] = set()
    third: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(module, is_package, node.level, node.module)
            names = [base] + [f"{base}.{a.name}" for a in node.names if f"{base}.{a.name}" in known]
        for name in names:
            top = name.split(".")[0]
            if top != "uvservo":
                if top and top != "__future__":
                    third.add(top)
                continue
            parts = name.split(".")
            for i in range(2, len(parts) + 1):
                prefix = ".".join(parts[:i])
                if prefix in known:
                    targets.add(prefix)
    # a module's own packages are initialised before it runs: importing them from inside is no edge
    own = {".".join(module.split(".")[:i]) for i in range(1, module.count(".") + 2)}
    return targets - own, third


def import_graph(
    package: Path = PACKAGE, transitional: dict[str, str] | None = None
) -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """``(module -> framework modules it imports, module -> third-party packages it imports)``.

    The imports of ``transitional`` (``module -> target``) are left out: see :data:`TRANSITIONAL`.
    """
    modules = framework_modules(package)
    known = set(modules)
    graph, third = {}, {}
    for name, path in modules.items():
        graph[name], third[name] = imports_of(name, path, known)
    for module, target in (transitional or {}).items():
        chain = {".".join(target.split(".")[:i]) for i in range(2, target.count(".") + 2)}
        graph[module] -= chain
    return graph, third


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as ``[a, b, ..., a]``, or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def reachable(graph: dict[str, set[str]], start: str) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        for nxt in graph.get(todo.pop(), ()):
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    return seen


def _in(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


@pytest.fixture(scope="module")
def graph():
    return import_graph(transitional=TRANSITIONAL)


def test_transitional_imports_sit_only_in_a_module_getattr():
    modules = framework_modules()
    for module, target in TRANSITIONAL.items():
        tree = ast.parse(modules[module].read_text(encoding="utf-8"))
        inside = {
            id(n)
            for f in tree.body
            if isinstance(f, ast.FunctionDef) and f.name == "__getattr__"
            for n in ast.walk(f)
        }
        found = [
            n for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and (n.module or "").startswith("uvservo.config")
        ]
        assert found, f"{module} no longer imports {target}: remove it from TRANSITIONAL"
        assert all(id(n) in inside for n in found), f"{module} imports the config layer outside __getattr__"


# ---------------------------------------------------------------- the scanner itself


def test_scanner_sees_function_level_relative_and_parent_imports(tmp_path):
    pkg = tmp_path / "uvservo"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("from .a import f\n")
    (pkg / "sub" / "a.py").write_text("def f():\n    from uvservo import b\n    import pydantic.fields\n")
    (pkg / "b.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import uvservo.c\nfrom uvservo.sub.a import f\n"
    )
    (pkg / "c.py").write_text("")
    g, third = import_graph(pkg)
    assert g["uvservo.sub"] == {"uvservo.sub.a"}
    assert g["uvservo.sub.a"] == {"uvservo.b"}  # not uvservo.sub, its own package
    assert g["uvservo.b"] == {"uvservo.sub", "uvservo.sub.a"}  # not uvservo.c: TYPE_CHECKING only
    assert third["uvservo.sub.a"] == {"pydantic"}
    assert find_cycle(g) in (["uvservo.b", "uvservo.sub", "uvservo.sub.a", "uvservo.b"],)
    assert find_cycle({"a": {"b"}, "b": set()}) is None


# ---------------------------------------------------------------- the framework


def test_framework_modules_are_found(graph):
    g, _ = graph
    assert {"uvservo.config", "uvservo.kinds", "uvservo.math.transforms", "uvservo.estimation.health"} <= set(g)


def test_no_import_cycle_among_framework_modules(graph):
    g, _ = graph
    cycle = find_cycle(g)
    assert cycle is None, "import cycle among framework modules: " + " -> ".join(cycle)


@pytest.mark.parametrize("layer", PURE)
def test_pure_core_imports_no_config_interfaces_registry_or_pydantic(graph, layer):
    g, third = graph
    bad = []
    for module in sorted(m for m in g if _in(m, layer)):
        reached = reachable(g, module) | {module}
        for other in sorted(reached):
            for forbidden in FORBIDDEN_IN_PURE:
                if _in(other, forbidden) or forbidden in third.get(other, set()):
                    bad.append(f"{module} reaches {forbidden} (through {other})")
    assert not bad, "\n".join(bad)


def test_pure_core_imports_only_the_pure_core_and_errors(graph):
    g, _ = graph
    allowed = (*PURE, "uvservo.errors")
    bad = [
        f"{m} imports {t}"
        for m in sorted(g)
        if any(_in(m, p) for p in PURE)
        for t in sorted(g[m])
        if not any(_in(t, a) for a in allowed)
    ]
    assert not bad, "\n".join(bad)


def _top(module: str) -> str:
    return ".".join(module.split(".")[:2])


def _layer_of() -> dict[str, int]:
    return {package: i for i, packages in enumerate(LAYERS) for package in packages}


def test_every_framework_module_has_a_layer(graph):
    g, _ = graph
    layer = _layer_of()
    missing = sorted({_top(m) for m in g if m != "uvservo" and _top(m) not in layer})
    assert not missing, f"add {missing} to LAYERS here and to the layers of docs/architecture.md"


def test_modules_import_only_lower_layers_and_their_own_package(graph):
    g, _ = graph
    layer = _layer_of()
    bad = [
        f"{m} (layer {layer[_top(m)]}) imports {t} (layer {layer[_top(t)]})"
        for m in sorted(g)
        if m != "uvservo"
        for t in sorted(g[m])
        if _top(t) != _top(m) and layer.get(_top(t), -1) >= layer.get(_top(m), len(LAYERS))
    ]
    assert not bad, "\n".join(bad)


def test_packages_never_import_what_they_must_not(graph):
    g, _ = graph
    bad = [
        f"{m} imports {t}"
        for package, never in NEVER.items()
        for m in sorted(g)
        if _in(m, package)
        for t in sorted(g[m])
        if any(_in(t, n) for n in never)
    ]
    assert not bad, "\n".join(bad)


def private_imports(module: str, path: Path) -> list[str]:
    """The private modules and names (a part starting with ``_``) of other uvservo packages ``module`` imports."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.ImportFrom) and node.level == 0:
            dotted, names = node.module or "", [a.name for a in node.names]
        elif isinstance(node, ast.Import):
            dotted, names = "", [a.name for a in node.names]
        else:
            continue
        for full in [dotted] if dotted else names:
            parts = full.split(".")
            if parts[0] != "uvservo" or _top(full) == _top(module):
                continue
            private = [p for p in parts[1:] if p.startswith("_") and not p.startswith("__")]
            if dotted:
                private += [n for n in names if n.startswith("_") and not n.startswith("__")]
            if private:
                found.append(f"{module}:{node.lineno} imports {full} {private}")
    return found


def test_the_harness_and_commands_use_only_public_names_of_other_packages():
    modules = framework_modules()
    bad = [hit for m, path in modules.items() if any(_in(m, p) for p in PUBLIC_ONLY) for hit in private_imports(m, path)]
    assert not bad, "\n".join(bad)


def test_the_private_import_scanner_finds_them(tmp_path):
    path = tmp_path / "m.py"
    path.write_text(
        "from uvservo.record import _json_default, summary\nimport uvservo.sim._hidden\n"
        "from uvservo.study._own import x\nfrom uvservo.record import ServoRecord\n"
    )
    found = private_imports("uvservo.study.core", path)
    assert len(found) == 2 and "_json_default" in found[0] and "_hidden" in found[1]


def test_architecture_doc_lists_the_layers():
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    for packages in LAYERS:
        for package in packages:
            assert f"`{package}`" in text, f"docs/architecture.md does not name {package}"


def test_bottom_module_imports_only_errors(graph):
    g, _ = graph
    for module, allowed in BOTTOM.items():
        assert g[module] <= allowed, f"{module} imports {sorted(g[module] - allowed)}"


def test_root_package_imports_nothing_at_import_time():
    tree = ast.parse((PACKAGE / "__init__.py").read_text(encoding="utf-8"))
    top_level = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    assert [ast.unparse(n) for n in top_level if not (isinstance(n, ast.ImportFrom) and n.module == "__future__")] == []


def _fresh(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    return out.stdout.strip()


def test_pure_math_loads_no_pydantic_in_a_fresh_interpreter():
    assert _fresh("import uvservo.math.transforms, sys; print('pydantic' in sys.modules)") == "False"


def test_pure_core_loads_no_config_or_registry_in_a_fresh_interpreter():
    code = (
        "import sys, uvservo.math, uvservo.geometry, uvservo.estimation; "
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'pydantic' "
        "or m in ('uvservo.config', 'uvservo.interfaces', 'uvservo.registry', 'uvservo.kinds')))"
    )
    assert _fresh(code) == "[]"


def test_import_uvservo_is_lazy_and_names_still_resolve():
    code = (
        "import sys, uvservo; before = sorted(m for m in sys.modules if m.startswith('uvservo.')); "
        "uvservo.make; uvservo.Pipeline; uvservo.ConfigError; "
        "print(before, 'uvservo.pipeline' in sys.modules)"
    )
    assert _fresh(code) == "[] True"


def test_every_public_name_of_uvservo_resolves():
    import uvservo

    missing = [name for name in uvservo.__all__ if not hasattr(uvservo, name)]
    assert not missing
    assert set(dir(uvservo)) >= set(uvservo.__all__)
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        uvservo.nope

"""The built-in plugins use only uvservo's public API, as a third-party package must."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

PLUGINS = Path(__file__).resolve().parents[1] / "plugins"


def _private_part(dotted: str) -> str | None:
    """The first private component of a ``uvservo.`` module path, else None."""
    parts = dotted.split(".")
    if parts[0] != "uvservo":
        return None
    return next((p for p in parts[1:] if _is_private(p)), None)


def _is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def private_uvservo_imports(source: str, filename: str = "<string>") -> list[str]:
    """``file:line: ...`` for every import of a private uvservo module or name in ``source``.

    Private: a module path component or an imported name that starts with
    ``_`` (dunders excepted) under ``uvservo``. Relative imports stay inside
    the importing package and are not checked; nor is ``uvservo_plugins``.
    """
    found = []
    for node in ast.walk(ast.parse(source, filename)):
        where = f"{filename}:{getattr(node, 'lineno', '?')}"
        if isinstance(node, ast.Import):
            for alias in node.names:
                part = _private_part(alias.name)
                if part:
                    found.append(f"{where}: import {alias.name} (private module {part!r})")
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            part = _private_part(node.module)
            if part:
                names = ", ".join(alias.name for alias in node.names)
                found.append(f"{where}: from {node.module} import {names} (private module {part!r})")
            elif node.module.split(".")[0] == "uvservo":
                for alias in node.names:
                    if _is_private(alias.name):
                        found.append(f"{where}: from {node.module} import {alias.name} (private name)")
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, (ast.Attribute, ast.Name))
            and getattr(node.func, "attr", getattr(node.func, "id", None)) in ("import_module", "__import__")
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            part = _private_part(node.args[0].value)
            if part:
                found.append(f"{where}: imports {node.args[0].value!r} dynamically (private module {part!r})")
    return found


def _plugin_files() -> list[Path]:
    return sorted(p for p in PLUGINS.rglob("*.py") if "__pycache__" not in p.parts)


def test_plugins_import_no_private_uvservo_name():
    files = _plugin_files()
    assert files, f"no plugin modules found under {PLUGINS}"
    found = []
    for path in files:
        found += private_uvservo_imports(path.read_text(encoding="utf-8"), str(path.relative_to(PLUGINS.parent)))
    if found:
        pytest.fail("plugins must use uvservo's public API only:\n" + "\n".join(found), pytrace=False)


@pytest.mark.parametrize(
    "source",
    [
        "import uvservo._private",
        "import uvservo.geometry._linalg as la",
        "from uvservo.geometry._linalg import trifocal_raw",
        "from uvservo.estimation.robust import _solve_irls",
        "from uvservo import geometry, _hidden",
        "import importlib\nimportlib.import_module('uvservo.geometry._checks')",
        "def f():\n    from uvservo.estimation.least_squares import _solve_lstsq",
    ],
)
def test_the_check_finds_private_imports(source):
    found = private_uvservo_imports(source, "plugin.py")
    assert len(found) == 1 and found[0].startswith("plugin.py:"), found


@pytest.mark.parametrize(
    "source",
    [
        "from uvservo.geometry import trifocal_raw",
        "import uvservo.estimation",
        "from uvservo import __version__",
        "from ._base import RecursiveJacobianEstimator",
        "from ._frame import _apply",
        "from uvservo_plugins._pybullet_world import World",
        "import numpy._core",
    ],
)
def test_the_check_allows_public_and_own_imports(source):
    assert private_uvservo_imports(source) == []


@pytest.mark.parametrize(
    "module, name",
    [
        ("uvservo.geometry", "trifocal_raw"),
        ("uvservo.geometry", "fundamental_raw"),
        ("uvservo.geometry", "camera_centre_raw"),
        ("uvservo.estimation", "solve_jacobian_lstsq_unchecked"),
        ("uvservo.estimation", "solve_jacobian_irls_unchecked"),
    ],
)
def test_the_plugins_fast_kernels_are_public_and_documented(module, name):
    mod = importlib.import_module(module)
    assert name in mod.__all__
    doc = getattr(mod, name).__doc__ or ""
    assert "Parameters" in doc and "Returns" in doc and "fast path" in doc


def test_no_plugin_reaches_into_another_objects_private_attributes():
    """``memory._neighbourhood`` is as private as an import of it: plugins touch only their own ``self._x``."""
    import ast as _ast
    from pathlib import Path as _Path

    offenders = []
    for path in sorted((_Path(__file__).resolve().parents[1] / "plugins").rglob("*.py")):
        for node in _ast.walk(_ast.parse(path.read_text())):
            if not (isinstance(node, _ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")):
                continue
            owner = node.value
            if isinstance(owner, _ast.Name) and owner.id in ("self", "cls"):
                continue
            if isinstance(owner, _ast.Call) and isinstance(owner.func, _ast.Name) and owner.func.id == "super":
                continue
            offenders.append(f"{path.name}:{node.lineno} {_ast.unparse(node)}")
    assert not offenders, "\n".join(offenders)


def test_every_servo_fault_of_uvservo_errors_ends_a_run_with_a_known_status():
    import uvservo.errors as errors
    from uvservo.record import STATUSES

    faults = {
        name: getattr(errors, name)
        for name in errors.__all__
        if isinstance(getattr(errors, name), type) and issubclass(getattr(errors, name), errors.ServoFault)
    }
    assert "ComponentFault" in faults and faults["ComponentFault"].status == "component_error"
    unknown = {name: cls.status for name, cls in faults.items() if cls.status not in STATUSES}
    assert not unknown, f"statuses not in uvservo.record.STATUSES: {unknown}"

"""The example plugin package works once its distribution is on the path, like any installed plugin.

Nothing is pip-installed. The fixture writes the ``*.dist-info`` directory
an installer would (``METADATA`` and ``entry_points.txt``, generated from the
package's ``pyproject.toml``) into a temporary directory, and every check
runs in a fresh interpreter with that directory and the package's source
on ``PYTHONPATH``: ``importlib.metadata`` finds the distribution there, as
it finds an installed one, and this process's registry (which caches what
it scanned) never sees the plugin.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from test_public_api import private_uvservo_imports

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "examples" / "plugin_package"
CONFIG_B = ROOT / "examples" / "configs" / "trifocal_b.toml"
GROUP = "uvservo.jacobian_estimators"
NAME = "kernel-least-squares"
TARGET = "uvservo_example.kernel_least_squares:KernelLeastSquaresJacobianEstimator"


def _project() -> dict:
    return tomllib.loads((PACKAGE / "pyproject.toml").read_text(encoding="utf-8"))["project"]


def write_dist_info(directory: Path) -> Path:
    """The ``<name>-<version>.dist-info`` of the package, as an installer writes it, in ``directory``."""
    project = _project()
    dist_info = directory / f"{project['name'].replace('-', '_')}-{project['version']}.dist-info"
    dist_info.mkdir(parents=True)
    (dist_info / "METADATA").write_text(
        f"Metadata-Version: 2.1\nName: {project['name']}\nVersion: {project['version']}\n", encoding="utf-8"
    )
    lines = []
    for group, entries in project["entry-points"].items():
        lines.append(f"[{group}]")
        lines += [f"{name} = {value}" for name, value in entries.items()]
        lines.append("")
    (dist_info / "entry_points.txt").write_text("\n".join(lines), encoding="utf-8")
    return dist_info


@pytest.fixture(scope="module")
def plugin_env(tmp_path_factory) -> dict[str, str]:
    """The environment of a process that sees the package as installed."""
    site = tmp_path_factory.mktemp("site")
    write_dist_info(site)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(site), str(PACKAGE), *filter(None, [os.environ.get("PYTHONPATH")])]
    )
    env["PYTHONDONTWRITEBYTECODE"] = "1"  # leave no __pycache__ in the example's source
    return env


def _run(args: list[str], env: dict[str, str], cwd: Path = ROOT, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(args, capture_output=True, text=True, env=env, cwd=cwd, timeout=timeout)


def test_the_package_registers_one_estimator_under_its_own_distribution():
    project = _project()
    assert project["name"] == "uvservo-example-plugins"
    assert project["entry-points"] == {GROUP: {NAME: TARGET}}


def test_the_package_uses_only_uvservos_public_api():
    found = []
    for path in sorted((PACKAGE / "uvservo_example").rglob("*.py")):
        found += private_uvservo_imports(path.read_text(encoding="utf-8"), str(path.relative_to(PACKAGE)))
    assert not found, "\n".join(found)


def test_uvservo_list_shows_it(plugin_env):
    proc = _run([sys.executable, "-m", "uvservo.cli", "list"], plugin_env)
    assert proc.returncode == 0, proc.stderr
    estimators = proc.stdout.split("jacobian_estimators:")[1].split("control_laws:")[0]
    lines = [line.split() for line in estimators.splitlines() if line.split()[:1] == [NAME]]
    assert lines == [[NAME, TARGET, "[uvservo-example-plugins]"]], proc.stdout
    assert "least-squares" in estimators  # the built-ins are still there


def test_a_run_on_paper_experiment_b_uses_it_and_converges(plugin_env, tmp_path):
    text = CONFIG_B.read_text(encoding="utf-8")
    assert '[estimator]\nname = "least-squares"\n' in text
    config = tmp_path / "kernel_b.toml"
    config.write_text(text.replace('[estimator]\nname = "least-squares"\n', f'[estimator]\nname = "{NAME}"\n'))
    out = tmp_path / "run"
    proc = _run(
        [sys.executable, "-m", "uvservo.cli", "run", str(config), "--set", "run.progress=false", "--out", str(out)],
        plugin_env,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert f"estimator={NAME}" in proc.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "converged", summary["reason"]
    assert summary["iterations"] < 100
    estimator = summary["config"]["estimator"]
    assert estimator["name"] == NAME
    assert {"bandwidth_rad", "forgetting", "health_max_relative_error"} <= set(estimator)
    assert (out / "record.npz").is_file()


def test_it_passes_the_conformance_kit(plugin_env):
    """The package's own test file, run as its README says: the kit on the class the registry loads."""
    proc = _run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "tests"], plugin_env, cwd=PACKAGE
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    from uvservo.testing import component_checks

    expected = 2 * len(component_checks("jacobian_estimators")) + 1  # two configurations, and the weights
    assert f"{expected} passed" in proc.stdout, proc.stdout
    assert "skipped" not in proc.stdout

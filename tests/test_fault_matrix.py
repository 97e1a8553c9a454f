"""Every feature with every estimator under every fault ends in a named status with finite commands
within the law's speed limit; a degenerate target never reports success.

The matrix is the one ``benchmarks/fault_matrix.py`` writes to docs/reliability.md.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

import uvservo
from uvservo import RunConfig, ScenarioConfig
from uvservo.errors import DegenerateGeometryError

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("fault_matrix", ROOT / "benchmarks" / "fault_matrix.py")
fm = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("fault_matrix", fm)  # its dataclasses look their module up
_spec.loader.exec_module(fm)

FAULTS = {f.name: f for f in fm.FAULTS}


@pytest.mark.parametrize("feature", fm.FEATURES)
@pytest.mark.parametrize("fault", FAULTS)
def test_fault_matrix(fault, feature):
    for estimator in fm.ESTIMATORS:
        o = fm.run_case(feature, estimator, FAULTS[fault])
        where = f"{feature} + {estimator} under {fault}: {o.status} ({o.reason})"
        assert o.status in uvservo.STATUSES, where
        assert o.status != "component_error", where
        assert o.finite, where
        assert o.max_speed_rad_s <= fm.MAX_JOINT_SPEED_RAD_S * (1 + 1e-9), where


def test_faults_are_what_they_say():
    # each fault does what it claims on one representative run
    assert fm.run_case("image-points", "broyden", FAULTS["lost points"]).status == "lost_features"
    assert fm.run_case("image-points", "broyden", FAULTS["joint limit"]).status == "joint_limit"
    assert len(FAULTS["30 % outliers"].scenario.points_m) == 12
    assert FAULTS["singular"].robot["q_start_rad"][4] == 0.0


COINCIDENT = tuple([(0.0, 0.0, 1.0)] * 6)


@pytest.mark.parametrize("feature", fm.FEATURES)
def test_coincident_target_is_degenerate_not_converged(feature):
    # the point on the optical axis looks the same from the goal: without the check image-points
    # reported converged after 0 iterations, 0.1 m and 20 deg away
    from helpers import make_pipeline

    p = make_pipeline(robot="puma560", feature=feature, run=RunConfig(progress=False, max_iterations=40))
    r = p.run(ScenarioConfig(points_m=COINCIDENT, translation_m=(0, 0, -0.1), rotation_deg=(0, 0, 20)))
    assert r.status == "degenerate_geometry", r.reason
    assert r.iterations == 0
    assert "distinct" in r.reason


@pytest.mark.parametrize("feature, minimum", [("image-points", 4), ("trifocal", 6), ("epipolar", 6), ("homography", 6)])
def test_start_needs_distinct_points(feature, minimum):
    f = uvservo.make("projective_features", feature)
    rng = np.random.default_rng(0)
    good = rng.uniform(100, 900, size=(8, 2))
    few = good.copy()
    few[minimum - 1:] = few[0]  # minimum - 1 distinct points
    with pytest.raises(DegenerateGeometryError, match=rf"initial view has {minimum - 1} distinct point\(s\) of 8 .*"
                                                       rf"at least {minimum} distinct points are needed"):
        f.start(few, good)
    with pytest.raises(DegenerateGeometryError, match=r"the desired view has 1 distinct point\(s\)"):
        f.start(good, np.repeat(good[:1], 8, axis=0))


def test_image_points_starts_on_four_distinct_points():
    f = uvservo.make("projective_features", "image-points")
    pts = np.array([[100.0, 100], [900, 100], [900, 900], [100, 900], [100, 900], [900, 900]])
    assert f.start(pts, pts + 1).shape == (12,)


def test_reliability_doc_lists_every_case():
    text = (ROOT / "docs" / "reliability.md").read_text()
    assert fm.COMMAND in text
    for fault in FAULTS:
        assert f"## {fault}" in text
    for feature in fm.FEATURES:
        assert f"| {feature} |" in text


def test_regenerating_keeps_the_hand_written_sections(tmp_path):
    page = tmp_path / "reliability.md"
    page.write_text(f"# title\n\n## Exit codes\n\nby hand\n\n{fm.BEGIN}\nold matrix\n{fm.END}\n\n## After\n\nalso by hand\n")
    fm.write_page(page, "## new matrix")
    text = page.read_text()
    assert text == f"# title\n\n## Exit codes\n\nby hand\n\n{fm.BEGIN}\n## new matrix\n{fm.END}\n\n## After\n\nalso by hand\n"
    fresh = tmp_path / "new.md"
    fm.write_page(fresh, "## new matrix")
    assert fm.BEGIN in fresh.read_text() and "## new matrix" in fresh.read_text()


def test_reliability_doc_gives_every_exit_code_and_signal():
    from uvservo.cli import EXIT_CODES

    text = (ROOT / "docs" / "reliability.md").read_text()
    assert text.count(fm.BEGIN) == 1 and text.count(fm.END) == 1
    hand = text.split(fm.BEGIN)[0]
    for code in EXIT_CODES:
        assert f"\n| {code} | " in hand, code
    for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGKILL"):
        assert name in hand, name
    assert "## What a resume keys on" in hand

"""Docs that stay true: the quick tables regenerated from their scripts, and numbers the docs quote from code.

When one of these fails after a change of behaviour, regenerate the page
with the command in the message and commit it with the change.
"""

import difflib
import importlib.util
import re
import sys
from pathlib import Path

import pytest

import uvservo

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def _script(relative: str):
    path = ROOT / relative
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[path.stem] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def _same(page: str, doc: Path, command: str, written: str | None = None) -> None:
    written = doc.read_text() if written is None else written
    if page != written:
        diff = "".join(
            difflib.unified_diff(written.splitlines(True), page.splitlines(True), f"{doc.name} (committed)", f"{doc.name} (now)", n=1)
        )
        pytest.fail(f"{doc.relative_to(ROOT)} is stale; regenerate it with\n    {command}\n{diff[:6000]}")


def test_estimator_table_is_current():
    table = _script("benchmarks/estimator_table.py")
    _same(table.doc_page(table.run_table()), DOCS / "estimators.md", table.COMMAND)


def test_feature_table_is_current():
    """The generated part of docs/features.md, re-run; the hand-written sections after it are not compared."""
    features = _script("examples/compare_features.py")
    runs = features.run_all()
    generated, kept = features.split_page((DOCS / "features.md").read_text())
    assert kept.startswith(features.KEPT_FROM), f"docs/features.md has no {features.KEPT_FROM.strip()!r} section"
    _same(features.doc_page(runs, features.unlimited_reruns(runs)), DOCS / "features.md", features.COMMAND, generated)


def test_feature_page_keeps_its_hand_written_sections():
    features = _script("examples/compare_features.py")
    old = "# An old page\n\nstale table\n" + features.KEPT_FROM + "\nhand-written, measured elsewhere\n\n## Planar\n\nmore\n"
    page = features.doc_page([], [], previous=old)
    generated, kept = features.split_page(page)
    assert kept == features.KEPT_FROM + "\nhand-written, measured elsewhere\n\n## Planar\n\nmore\n"
    assert "stale table" not in generated and generated.startswith("# Projective features compared\n")
    assert features.doc_page([], []) == generated  # no previous page: the generated part alone


def test_method_iteration_counts_of_central_and_forward_differences():
    """docs/method.md section 4 quotes the iterations of B-F with central and with forward differences."""
    text = (DOCS / "method.md").read_text()
    quoted = re.search(r"central / forward: (B .*?); `uvservo run", text, re.S).group(1)
    pairs = dict(re.findall(r"([B-F]) (\d+ / \d+)", " ".join(quoted.split())))
    assert set(pairs) == set("BCDEF"), quoted
    for label in "BCDEF":
        counts = []
        for mode in ("central", "forward"):
            config = uvservo.load_config(
                ROOT / "examples" / "configs" / f"trifocal_{label.lower()}.toml",
                ["run.progress=false", f"run.exploration='{mode}'"],
            )
            record = uvservo.Pipeline.from_config(config).run(config.scenario)
            assert record.converged, (label, mode, record.reason)
            counts.append(record.iterations)
        assert pairs[label] == f"{counts[0]} / {counts[1]}", f"docs/method.md section 4, {label}: now {counts[0]} / {counts[1]}"


def test_method_joint_limit_margin_is_the_default():
    text = " ".join((DOCS / "method.md").read_text().split())
    margin = uvservo.load("control_laws", "proportional").Config().joint_limit_margin_rad
    assert f"`control.joint_limit_margin_rad` ({margin:g} rad)" in text


def test_random_goals_doc_names_the_goals_the_test_runs():
    test = (ROOT / "tests" / "test_random_goals.py").read_text()
    seed, n = map(int, re.search(r"SEED, N_GOALS = (\d+), (\d+)", test).groups())
    config = re.search(r'CONFIG = .*"([\w.]+\.toml)"', test).group(1)
    text = " ".join((DOCS / "random_goals.md").read_text().split())
    assert f"`tests/test_random_goals.py` holds {n} of them" in text
    assert f"runs the first {n} goals of the seed-{seed} set (the same goals as the first {n} of the sweep above) with `{config}`" in text
    assert f"python examples/random_goals.py -n {n} --seed {seed} --config examples/configs/{config}" in text


def test_random_goals_help_names_the_default_config():
    script = _script("examples/random_goals.py")
    assert script.REFERENCE_CONFIG.name == "reference_kinematic.toml"
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit):
        script.main(["--help"])
    assert "reference_kinematic.toml" in out.getvalue() and "trifocal_f.toml" not in out.getvalue()


def test_features_doc_says_what_the_default_coordinates_are():
    text = " ".join((DOCS / "features.md").read_text().split())
    frame = uvservo.load("projective_features", "trifocal").Config()
    assert frame.coordinates == "normalized"
    assert "in pixel coordinates" not in text
    assert "normalized by a similarity fixed at teaching" in text


def test_record_doc_lists_every_key():
    """docs/record.md gives every key a run can write (a simulated run with J and nu recorded)."""
    config = uvservo.load_config(
        ROOT / "examples" / "configs" / "trifocal_b.toml",
        ["run.progress=false", "run.max_iterations=2", "run.record_jacobian=true", "run.record_reference_jacobian=true"],
    )
    keys = uvservo.Pipeline.from_config(config).run(config.scenario).arrays()
    doc = (DOCS / "record.md").read_text()
    missing = [k for k in keys if f"| `{k}` |" not in doc]
    assert not missing, f"docs/record.md does not describe {missing}"


def test_reproduction_table_is_current(tmp_path):
    """docs/reproduction.md's kinematic table, re-run; the statuses are the paper's."""
    import io

    from uvservo.study.reproduce import doc_markers, doc_table, reproduce

    rows = reproduce(tmp_path, "kinematic", figures=False, stream=io.StringIO())
    by_key = {r.key: r for r in rows}
    for key in ("B", "C", "D", "D_beta0.1", "D_beta0.9", "E", "F", "F_beta0"):
        assert by_key[key].status == "converged" and by_key[key].points_stayed_in_view, (key, by_key[key].reason)
    assert by_key["F_beta1"].status != "converged"
    assert all(r.as_in_paper in ("yes", "") for r in rows)
    begin, end = doc_markers("kinematic")
    text = (DOCS / "reproduction.md").read_text()
    block = text.split(begin, 1)[1].split(end, 1)[0].strip()
    if block != doc_table(rows):
        diff = "".join(difflib.unified_diff(block.splitlines(True), doc_table(rows).splitlines(True), "committed", "now", n=0))
        pytest.fail(
            "docs/reproduction.md's kinematic table is stale; regenerate it with\n"
            f"    uvservo reproduce --out results --update-doc docs/reproduction.md\n{diff}"
        )

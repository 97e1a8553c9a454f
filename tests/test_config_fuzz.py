"""Fuzz the config loader: any document, as TOML text or raw bytes, loads and builds a pipeline or raises
ConfigError / RegistryError with a message; never another exception. The servo is not run."""

from __future__ import annotations

import json
import math
import sys

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from uvservo import Pipeline
from uvservo.config import RunConfig, ScenarioConfig, load_config
from uvservo.errors import ConfigError, RegistryError
from uvservo.kinds import KINDS
from uvservo.registry import default_registry

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

REG = default_registry()
TABLES = {k.table: k.kind for k in KINDS}
NAMES = {table: sorted(REG.names(kind)) for table, kind in TABLES.items()}
# every parameter any component of the kind takes, so that documents reach each component's own validation
KEYS = {
    table: sorted({f for n in NAMES[table] for f in REG.load(kind, n).Config.model_fields})
    for table, kind in TABLES.items()
}
KEYS["scenario"] = sorted(ScenarioConfig.model_fields)
KEYS["run"] = sorted(RunConfig.model_fields)
ALL_TABLES = sorted(KEYS)

FUZZ = settings(
    derandomize=True,
    max_examples=250,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    database=None,
)

# text without surrogates (not encodable as UTF-8 TOML)
TEXT = st.text(st.characters(exclude_categories=("Cs",)), max_size=12)
SCALARS = st.one_of(
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.sampled_from([0, 1, -1, 2, 6, 12, 10**6]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, 0.5, 1e-9, -0.3, 179.9, 181.0]),
    st.booleans(),
    TEXT,
    st.sampled_from(["none", "None", "auto", "all", "clamp", "tukey", "central", "image-spiral", "target"]),
    st.sampled_from([n for names in NAMES.values() for n in names]),
)
VALUES = st.recursive(
    SCALARS,
    lambda inner: st.one_of(
        st.lists(inner, max_size=7),
        st.dictionaries(st.one_of(TEXT, st.sampled_from([k for ks in KEYS.values() for k in ks])), inner, max_size=3),
    ),
    max_leaves=12,
)


def toml_string(text: str) -> str:
    # JSON escapes are TOML's, but TOML also forbids DEL unescaped
    return json.dumps(text, ensure_ascii=False).replace("\x7f", "\\u007f")


def toml_key(key: str) -> str:
    return toml_string(key)


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return toml_string(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def to_toml(doc: dict) -> str:
    lines = []
    for key, value in doc.items():
        if not isinstance(value, dict):
            lines.append(f"{toml_key(key)} = {toml_value(value)}")
    for key, value in doc.items():
        if isinstance(value, dict):
            lines.append(f"[{toml_key(key)}]")
            lines += [f"{toml_key(k)} = {toml_value(v)}" for k, v in value.items()]
    return "\n".join(lines) + "\n"


FIELDS = {(table, n): REG.load(kind, n).Config.model_fields for table, kind in TABLES.items() for n in NAMES[table]}
FIELDS.update({("scenario", None): ScenarioConfig.model_fields, ("run", None): RunConfig.model_fields})


def near(default):
    """Values close to a field's default: the same type, edge cases of it, or its neighbours' types."""
    if isinstance(default, bool):
        return st.one_of(st.booleans(), st.sampled_from([0, 1, "true"]))
    if isinstance(default, int):
        return st.one_of(st.integers(-3, 3000), st.just(default), st.floats(0, 10), st.booleans())
    if isinstance(default, float):
        return st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.just(default), st.integers(-2, 5),
                         st.sampled_from(["none", "0.5", True]))
    if isinstance(default, tuple):
        return st.one_of(
            st.tuples(*[near(d) for d in default]).map(list),
            st.lists(st.floats(-200, 200), min_size=max(0, len(default) - 1), max_size=len(default) + 1),
        )
    if default is None:
        return st.one_of(st.just("none"), st.floats(-1, 10), st.integers(-1, 20),
                         st.lists(st.floats(-1, 2), min_size=2, max_size=3), st.lists(st.lists(st.floats(-1, 2),
                                                                                               min_size=3, max_size=3),
                                                                                      min_size=3, max_size=13))
    if isinstance(default, str):
        return st.one_of(st.just(default), TEXT, st.sampled_from(["none", "auto", "all", "clamp", "affine", "full"]))
    return VALUES


@st.composite
def table(draw, name: str):
    """A table with mostly plausible content, so documents get past the top level to each component's checks."""
    out = {}
    component = None
    # hypothesis favours the small end of a range: the plausible choice sits at 0
    if name in NAMES:
        if draw(st.integers(0, 19)) != 19:
            component = draw(st.sampled_from(NAMES[name]))
            out["name"] = component
        elif draw(st.booleans()):
            out["name"] = draw(SCALARS)
    fields = FIELDS.get((name, component), {})
    for _ in range(draw(st.integers(0, 2))):
        if fields and draw(st.integers(0, 5)) != 5:
            key = draw(st.sampled_from(sorted(fields)))
            value = draw(near(fields[key].default) if draw(st.integers(0, 3)) != 3 else VALUES)
        else:
            key, value = draw(st.one_of(st.sampled_from(KEYS.get(name) or ["x"]), TEXT)), draw(VALUES)
        out[key] = value
    return out


@st.composite
def documents(draw):
    doc = {}
    for name in ALL_TABLES:
        # component tables mostly present, scenario and run sometimes
        if draw(st.integers(0, 29)) != 29 if name in NAMES else draw(st.booleans()):
            doc[name] = draw(table(name))
    if draw(st.integers(0, 9)) == 9:
        key = draw(TEXT)
        doc[key] = draw(st.one_of(VALUES, table(key)))
    return doc


def check_loads(path, overrides=None):
    try:
        cfg = load_config(path, overrides)
        Pipeline.from_config(cfg)
    except (ConfigError, RegistryError) as err:
        assert str(err).strip(), "an error without a message"


@given(doc=documents())
@FUZZ
def test_random_documents(tmp_path_factory, doc):
    text = to_toml(doc)
    tomllib.loads(text)  # the documents are valid TOML: the fuzz reaches validation, not just the parser
    path = tmp_path_factory.mktemp("fuzz") / "c.toml"
    path.write_text(text, encoding="utf-8")
    check_loads(path)


VALID = to_toml({t: {"name": NAMES[t][0]} for t in NAMES})


@given(data=st.one_of(st.binary(max_size=200), st.binary(max_size=40).map(lambda b: VALID.encode() + b)))
@FUZZ
def test_raw_bytes(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("fuzz") / "c.toml"
    path.write_bytes(data)
    check_loads(path)


@given(
    flips=st.lists(st.tuples(st.integers(0, len(VALID) - 1), st.integers(0, 255)), min_size=1, max_size=6)
)
@FUZZ
def test_mutated_valid_file(tmp_path_factory, flips):
    data = bytearray(VALID.encode())
    for i, b in flips:
        data[i] = b
    path = tmp_path_factory.mktemp("fuzz") / "c.toml"
    path.write_bytes(bytes(data))
    check_loads(path)


@given(
    overrides=st.lists(
        st.tuples(
            st.sampled_from(ALL_TABLES), st.one_of(st.sampled_from(sorted({k for ks in KEYS.values() for k in ks})), TEXT),
            st.one_of(VALUES.map(toml_value), TEXT),
        ).map(lambda t: f"{t[0]}.{t[1]}={t[2]}"),
        max_size=4,
    )
)
@FUZZ
def test_random_overrides(tmp_path_factory, overrides):
    path = tmp_path_factory.mktemp("fuzz") / "c.toml"
    path.write_text(VALID)
    check_loads(path, overrides)


@pytest.mark.parametrize("table", sorted(NAMES))
def test_the_valid_base_builds(tmp_path, table):
    path = tmp_path / "c.toml"
    path.write_text(VALID)
    assert Pipeline.from_config(load_config(path)).names[table] == NAMES[table][0]

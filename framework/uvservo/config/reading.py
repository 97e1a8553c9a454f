"""Reading configs: TOML files, ``--set`` overrides, and validation into a :class:`PipelineConfig`.

A config is read only from a regular file of at most
:data:`MAX_CONFIG_BYTES` (a FIFO, a device such as ``/dev/zero`` or a socket
is refused before it is opened, so that reading cannot block), must be UTF-8
without a byte-order mark, and may nest tables and arrays at most
:data:`MAX_NESTING` deep. Every way a config can be wrong ends in a
:class:`~uvservo.errors.ConfigError` that names the file or the key.
"""

from __future__ import annotations

import codecs
import os
import re
import stat
import sys
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from uvservo.component import format_validation_error
from uvservo.errors import ConfigError

from .models import PipelineConfig, RunConfig, ScenarioConfig

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "MAX_CONFIG_BYTES",
    "MAX_NESTING",
    "tomllib",
    "read_toml",
    "load_config",
    "parse_config",
    "apply_overrides",
]

#: the largest config file read, bytes (pipeline configs are a few hundred bytes; sweep files a few kB)
MAX_CONFIG_BYTES = 4 * 1024 * 1024
#: the deepest nesting of tables and arrays a config may have (the deepest config uvservo reads nests 3)
MAX_NESTING = 32

_FILE_TYPES = (
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def _not_regular(mode: int) -> str | None:
    """What a file of ``mode`` is when it is not a regular file, or None."""
    if stat.S_ISREG(mode):
        return None
    if stat.S_ISDIR(mode):
        return "a directory"
    return next((name for test, name in _FILE_TYPES if test(mode)), "not a regular file")


def _read_bytes(path: Path, what: str) -> bytes:
    """The bytes of the regular file ``path``, at most :data:`MAX_CONFIG_BYTES`; never blocks on a FIFO or device."""
    where = f"{what} '{path}'"
    try:
        kind = _not_regular(os.stat(path).st_mode)
        if kind is None:
            # O_NONBLOCK: should the path turn into a FIFO after the test, opening it does not wait for a writer
            fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
            with os.fdopen(fd, "rb") as f:
                kind = _not_regular(os.fstat(f.fileno()).st_mode)
                raw = f.read(MAX_CONFIG_BYTES + 1) if kind is None else b""
    except (FileNotFoundError, NotADirectoryError):
        raise ConfigError(f"{where} does not exist") from None
    except OSError as err:
        raise ConfigError(f"{where} cannot be read: {err.strerror or err}") from None
    if kind is not None:
        raise ConfigError(f"{where} is {kind}; a TOML file (a regular file) was expected")
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError(
            f"{where} is larger than {MAX_CONFIG_BYTES // (1024 * 1024)} MiB; a TOML config of a few kB was expected"
        )
    return raw


def _decode(raw: bytes, where: str) -> str:
    if raw.startswith(codecs.BOM_UTF8):
        raise ConfigError(
            f"{where} starts with a UTF-8 byte-order mark (BOM), which is not accepted: "
            "save it as UTF-8 without a BOM"
        )
    if raw.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        raise ConfigError(
            f"{where} is not UTF-8 text: it starts with a UTF-16 byte-order mark; save it as UTF-8 without a BOM"
        )
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ConfigError(
            f"{where} is not UTF-8 text (byte {err.start} is {raw[err.start:err.start + 1]!r}); "
            "a TOML file was expected"
        ) from None


_KEY = re.compile(r"[\w.\-\s\"']+")


def _check_key_depth(text: str, where: str) -> None:
    """Refuse a dotted key or table header deeper than :data:`MAX_NESTING` before TOML reads it.

    The TOML reader spends memory growing with the square of a dotted key's
    depth: a line ``a.a.a...= 1`` of 100,000 parts would exhaust it.
    """
    for number, line in enumerate(text.splitlines(), 1):
        head = line.lstrip()
        if head.count(".") < MAX_NESTING:
            continue
        key = head[1:].split("]", 1)[0] if head.startswith("[") else head.split("=", 1)[0]
        if key.count(".") >= MAX_NESTING and _KEY.fullmatch(key.strip("[ ")):
            raise ConfigError(f"{where}: line {number} nests tables more than {MAX_NESTING} levels deep")


def _loads(text: str, where: str) -> dict[str, Any]:
    _check_key_depth(text, where)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{where} is not valid TOML: {err}") from None
    except RecursionError:
        raise ConfigError(f"{where} nests arrays or tables too deeply (at most {MAX_NESTING} levels)") from None


def _too_deep(data: Any, limit: int = MAX_NESTING) -> bool:
    """Whether ``data`` nests dicts and lists more than ``limit`` deep (walked without recursion)."""
    stack = [(data, 0)]
    while stack:
        value, depth = stack.pop()
        if isinstance(value, dict):
            children = value.values()
        elif isinstance(value, (list, tuple)):
            children = value
        else:
            continue
        if depth >= limit:
            return True
        stack.extend((child, depth + 1) for child in children)
    return False


def _check_depth(data: Any, where: str) -> None:
    if _too_deep(data):
        raise ConfigError(f"{where} nests arrays or tables more than {MAX_NESTING} levels deep")


def read_toml(path: str | Path, what: str = "Config file") -> dict[str, Any]:
    """The TOML document at ``path`` as a dict.

    Raises
    ------
    ConfigError
        The file is missing, unreadable, not a regular file (a directory,
        FIFO or device), larger than :data:`MAX_CONFIG_BYTES`, not UTF-8 (or
        UTF-8 with a byte-order mark), not TOML, or nested more than
        :data:`MAX_NESTING` deep; the message names ``what`` and the path.
    """
    path = Path(path)
    where = f"{what} '{path}'"
    data = _loads(_decode(_read_bytes(path, what), where), where)
    _check_depth(data, where)
    return data


def load_config(path: str | Path, overrides: list[str] | None = None) -> PipelineConfig:
    """Read a TOML pipeline config, apply ``dotted.key=value`` overrides, validate."""
    path = Path(path)
    data = read_toml(path)
    data = apply_overrides(data, overrides or [])
    return parse_config(data, source=f"config '{path}'")


def parse_config(data: dict[str, Any], source: str = "config") -> PipelineConfig:
    """Validate a config mapping. Component parameters are checked when built."""
    _check_depth(data, f"The {source}")
    try:
        return PipelineConfig.model_validate(data)
    except ValidationError as err:
        lines = []
        for e in err.errors():
            loc = e["loc"]
            # suggest among the keys of the table the bad key sits in
            table = {"scenario": ScenarioConfig, "run": RunConfig}.get(str(loc[0])) if len(loc) == 2 else None
            fields = (table or PipelineConfig).model_fields
            one = ValidationError.from_exception_data(err.title, [_line_error(e)])
            lines.append(format_validation_error(one, "", fields))
        raise ConfigError(f"Invalid {source}:\n" + "\n".join(lines)) from None


def _line_error(e: dict[str, Any]) -> dict[str, Any]:
    out = {"type": e["type"], "loc": e["loc"], "input": e.get("input")}
    if "ctx" in e:
        out["ctx"] = e["ctx"]
    return out


def _parse_value(text: str, key: str) -> Any:
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text
    except RecursionError:
        raise ConfigError(f"--set {key}: the value nests arrays or tables too deeply (at most {MAX_NESTING} levels)") from None
    _check_depth(value, f"--set {key}: the value")
    return value


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Apply ``--set`` overrides such as ``control.gain=0.3`` or ``scenario.rotation_deg=[0,0,85]``.

    Values are parsed as TOML values; anything that does not parse is a
    string. An override holding a line break is refused (TOML would read
    only its first line), as is a key path deeper than :data:`MAX_NESTING`.
    """
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set expects dotted.key=value, got '{item}'")
        key, value = item.split("=", 1)
        if "\n" in item or "\r" in item:
            raise ConfigError(
                f"--set {key.strip()!r}: the override holds a line break ({item!r}); give one dotted.key=value on "
                "one line, and each further setting as its own --set"
            )
        parts = key.strip().split(".")
        if any(not p for p in parts):
            raise ConfigError(f"--set expects dotted.key=value, got '{item}'")
        if len(parts) > MAX_NESTING:
            raise ConfigError(f"--set {key[:60]}...: the key nests {len(parts)} tables, at most {MAX_NESTING} are allowed")
        node = out
        for p in parts[:-1]:
            child = node.get(p)
            if child is None:
                child = node[p] = {}
            elif not isinstance(child, dict):
                raise ConfigError(f"--set {key}: '{p}' is not a table")
            else:
                child = node[p] = dict(child)
            node = child
        node[parts[-1]] = _parse_value(value.strip(), key.strip())
    return out

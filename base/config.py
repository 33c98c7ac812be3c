"""The typed YAML loader every command uses: schemas, ``extends``, ``--set``, errors, hashing.

Both command-line tools (``datagen`` and ``monorec``) load their configuration
with :func:`load_config`; each package declares its own sections (the model's
in :mod:`monorec.config`, the pipeline's in :mod:`datagen.config`, training's
in :mod:`monorec.training.config`) and code below the CLIs takes the typed
objects (or plain keyword arguments), never dicts of strings.

* Files are read with ``yaml.safe_load``. A file may give any subset of the
  keys: the rest keep the schema's defaults, which are the paper's values.
  A file over :data:`base.limits.MAX_CONFIG_BYTES` (1 MiB) is refused
  unread past that (``--config /dev/zero`` fails at once).
* Unknown keys, wrong types and out-of-range values are rejected with a
  :class:`ConfigError` whose message names the key and the file (or the
  ``--set`` override) it came from.
* ``extends: other.yaml`` at the top of a file loads that file first (path
  relative to the file) and lets this one override it.
* ``--set section.key=value`` overrides any value; the value is parsed as YAML
  (``12``, ``0.4``, ``[256, 512]``, ``null``, ``true``).

A schema is a tree of frozen dataclasses whose fields are made with
:func:`setting` (default, doc string, optional ``ge``/``gt``/``le``/``lt``
bounds) and :func:`section`; a class may define ``check()`` returning
``[(key, message), ...]`` for rules that involve several fields.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import types
import typing
from dataclasses import field
from pathlib import Path
from typing import Any, Literal, Mapping, Sequence, Union

import yaml

from base.limits import MAX_CONFIG_BYTES


class ConfigError(ValueError):
    """A configuration value was rejected; the message names key and source."""


def setting(default: Any, doc: str = "", *, hashed: bool = True, **bounds: float) -> Any:
    """A scalar field of a config schema: its default, a doc string and optional bounds.

    ``hashed=False`` leaves the key out of :func:`config_hash`: for a switch
    that changes how a run gets its inputs, never its results (``runtime.offline``).
    """
    metadata = {"doc": doc, **bounds} if hashed else {"doc": doc, "hashed": False, **bounds}
    if isinstance(default, dict):
        return field(default_factory=lambda: dict(default), metadata=metadata)
    return field(default=default, metadata=metadata)


def section(cls: type) -> Any:
    """A nested section of a config schema, defaulting to ``cls()``."""
    return field(default_factory=cls)


# ----------------------------------------------------------------- the loader


def load_config(schema: type, path: Union[str, Path, None] = None, overrides: Sequence[str] = ()) -> Any:
    """Load a YAML file (or only defaults) and ``--set`` overrides into ``schema``.

    Args:
        schema: the root dataclass (``datagen.config.PipelineConfig``,
            ``monorec.training.config.TrainConfig``).
        path: YAML file; ``None`` gives the defaults.
        overrides: ``"section.key=value"`` strings, applied in order after the file.

    Raises:
        ConfigError: a missing or malformed file, an unknown key, a wrong type or
            an out-of-range value; the message names the key and its source.
    """
    raw: dict = {}
    origin: dict[str, str] = {}
    if path is not None:
        path = Path(path)
        raw = _read_with_extends(path, origin, seen=())
    for item in overrides:
        key, value = parse_override(item)
        _set_dotted(raw, key, value, item)
        parts = key.split(".")
        for i in range(1, len(parts)):
            origin.setdefault(".".join(parts[:i]), f"--set {item}")
        origin[key] = f"--set {item}"
    return _build(schema, raw, "", origin, str(path) if path else "defaults")


def _read_with_extends(path: Path, origin: dict[str, str], seen: tuple) -> dict:
    """Read a YAML file; ``extends: other.yaml`` (relative to it) loads a base first."""
    if path.resolve() in seen:
        raise ConfigError(f"{path}: 'extends' forms a cycle")
    text = _read_config_text(path)
    try:
        loaded = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    if loaded is None:
        loaded = {}
    if not isinstance(loaded, dict):
        raise ConfigError(f"{path}: the top level must be a mapping of sections, got {type(loaded).__name__}")
    base: dict = {}
    parent = loaded.pop("extends", None)
    if parent is not None:
        if not isinstance(parent, str):
            raise ConfigError(f"{path}: extends: expected a file name, got {parent!r}")
        base = _read_with_extends(path.parent / parent, origin, seen + (path.resolve(),))
    _record_origin(loaded, "", str(path), origin)
    return _merge(base, loaded)


def _read_config_text(path: Path) -> str:
    """The file's text; at most :data:`~base.limits.MAX_CONFIG_BYTES` + 1 bytes are read (``/dev/zero``: at once)."""
    try:
        with open(path, "rb") as handle:
            data = handle.read(MAX_CONFIG_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config file: {exc.strerror or exc}") from None
    if len(data) > MAX_CONFIG_BYTES:
        raise ConfigError(
            f"{path}: larger than the config file limit of {MAX_CONFIG_BYTES // 1024} KiB "
            f"({MAX_CONFIG_BYTES} bytes): not a config file"
        )
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text (byte {exc.start}): not a config file") from None


def _merge(base: dict, top: dict) -> dict:
    out = dict(base)
    for key, value in top.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def parse_override(item: str) -> tuple[str, Any]:
    """Split ``"a.b=value"`` into the key and the YAML-parsed value."""
    key, sep, text = item.partition("=")
    key = key.strip()
    if not sep or not key or any(not part for part in key.split(".")):
        raise ConfigError(f"--set {item}: expected section.key=value")
    try:
        value = yaml.safe_load(text) if text.strip() else ""
    except yaml.YAMLError as exc:
        raise ConfigError(f"--set {item}: the value is not valid YAML: {exc}") from None
    return key, value


def _record_origin(raw: Any, prefix: str, source: str, origin: dict[str, str]) -> None:
    if isinstance(raw, dict):
        for key, value in raw.items():
            dotted = f"{prefix}{key}"
            origin[dotted] = source
            _record_origin(value, dotted + ".", source, origin)


def _set_dotted(raw: dict, key: str, value: Any, item: str) -> None:
    node = raw
    parts = key.split(".")
    for part in parts[:-1]:
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        if not isinstance(child, dict):
            raise ConfigError(f"--set {item}: '{part}' is a value, not a section")
        node = child
    node[parts[-1]] = value


def _source_of(key: str, origin: Mapping[str, str], default: str) -> str:
    while key:
        if key in origin:
            return origin[key]
        key = key.rpartition(".")[0]
    return default


def _build(cls: type, raw: Any, prefix: str, origin: Mapping[str, str], default_source: str) -> Any:
    where = prefix.rstrip(".") or "<top level>"
    if not isinstance(raw, dict):
        src = _source_of(prefix.rstrip("."), origin, default_source)
        raise ConfigError(f"{src}: {where}: expected a mapping (section), got {raw!r}")
    hints = typing.get_type_hints(cls)
    names = {f.name: f for f in dataclasses.fields(cls)}
    for key in raw:
        if key not in names:
            dotted = f"{prefix}{key}"
            known = ", ".join(sorted(names))
            raise ConfigError(
                f"{_source_of(dotted, origin, default_source)}: unknown key '{dotted}' (known in {where}: {known})"
            )
    values = {}
    for name, f in names.items():
        dotted = f"{prefix}{name}"
        if name not in raw:
            continue
        typ = hints[name]
        if dataclasses.is_dataclass(typ):
            values[name] = _build(typ, raw[name], dotted + ".", origin, default_source)
            continue
        src = _source_of(dotted, origin, default_source)
        value = _convert(raw[name], typ, dotted, src)
        _check_bounds(value, f, dotted, src)
        values[name] = value
    obj = cls(**values)
    check = getattr(obj, "check", None)
    for key, message in check() if check else []:
        dotted = f"{prefix}{key}"
        raise ConfigError(f"{_source_of(dotted, origin, default_source)}: {dotted}: {message}")
    return obj


def _type_name(typ: Any) -> str:
    """A readable annotation: ``int``, ``tuple[int, int]``, ``'a' | 'b'``, ``str | null``."""
    origin, args = typing.get_origin(typ), typing.get_args(typ)
    if origin is Literal:
        return " \\| ".join(repr(a) for a in args)
    if origin in (Union, types.UnionType):
        return " or ".join("null" if a is type(None) else _type_name(a) for a in args)
    if origin in (tuple, dict):
        inner = ", ".join("..." if a is Ellipsis else _type_name(a) for a in args)
        return f"{origin.__name__}[{inner}]"
    return getattr(typ, "__name__", None) or str(typ).replace("typing.", "")


def _convert(value: Any, typ: Any, key: str, src: str) -> Any:
    """Check ``value`` against the annotation ``typ`` and convert lists to tuples."""

    def fail(expected: str) -> ConfigError:
        return ConfigError(f"{src}: {key}: expected {expected}, got {value!r}")

    origin = typing.get_origin(typ)
    args = typing.get_args(typ)
    if origin in (Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        if len(inner) == 1:
            return _convert(value, inner[0], key, src)
        raise TypeError(f"unsupported union {typ}")
    if origin is Literal:
        if value not in args:
            raise fail("one of " + ", ".join(repr(a) for a in args))
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise fail(f"a list ({_type_name(typ)})")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{key}[{i}]", src) for i, v in enumerate(value))
        if len(value) != len(args):
            raise fail(f"a list of {len(args)} values")
        return tuple(_convert(v, a, f"{key}[{i}]", src) for i, (v, a) in enumerate(zip(value, args)))
    if origin is dict:
        if not isinstance(value, dict):
            raise fail("a mapping")
        kt, vt = args
        return {_convert(k, kt, f"{key}.{k}", src): _convert(v, vt, f"{key}.{k}", src) for k, v in value.items()}
    if typ is bool:
        if not isinstance(value, bool):
            raise fail("true or false")
        return value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise fail("an integer")
        return value
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise fail("a number")
        return float(value)
    if typ is str:
        if not isinstance(value, str):
            raise fail("a string")
        return value
    raise TypeError(f"unsupported config type {typ} for {key}")


def _check_bounds(value: Any, f: dataclasses.Field, key: str, src: str) -> None:
    meta = f.metadata
    items = value if isinstance(value, tuple) else (value,)
    for v in items:
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            continue
        for name, test, word in (
            ("ge", lambda a, b: a >= b, ">="),
            ("gt", lambda a, b: a > b, ">"),
            ("le", lambda a, b: a <= b, "<="),
            ("lt", lambda a, b: a < b, "<"),
        ):
            if name in meta and not test(v, meta[name]):
                raise ConfigError(f"{src}: {key}: must be {word} {meta[name]}, got {value!r}")


# ------------------------------------------------------------------- helpers


def to_plain(obj: Any) -> Any:
    """A config object as plain YAML/JSON data (tuples become lists)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (tuple, list)):
        return [to_plain(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_plain(v) for k, v in obj.items()}
    return obj


def _hashed_plain(obj: Any) -> Any:
    """:func:`to_plain` without the keys made with ``setting(..., hashed=False)``."""
    if dataclasses.is_dataclass(obj):
        fields = [f for f in dataclasses.fields(obj) if f.metadata.get("hashed", True)]
        return {f.name: _hashed_plain(getattr(obj, f.name)) for f in fields}
    if isinstance(obj, (tuple, list)):
        return [_hashed_plain(v) for v in obj]
    if isinstance(obj, dict):
        return {k: _hashed_plain(v) for k, v in obj.items()}
    return obj


def config_hash(*sections: Any) -> str:
    """A short, stable hash of config sections (for cache keys); ``hashed=False`` keys do not count."""
    text = json.dumps([_hashed_plain(s) for s in sections], sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def dump_yaml(obj: Any) -> str:
    """The config as YAML text, keys in schema order."""
    return yaml.safe_dump(to_plain(obj), sort_keys=False)


def describe_schema(cls: type, prefix: str = "") -> list[tuple[str, str, Any, str]]:
    """``(key, type, default, doc)`` for every leaf of the schema (for docs)."""
    rows = []
    hints = typing.get_type_hints(cls)
    defaults = cls()
    for f in dataclasses.fields(cls):
        typ = hints[f.name]
        key = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(typ):
            rows.extend(describe_schema(typ, key + "."))
        else:
            rows.append((key, _type_name(typ), to_plain(getattr(defaults, f.name)), f.metadata.get("doc", "")))
    return rows


def markdown_reference(cls: type) -> str:
    """The schema as a Markdown table (docs/configuration.md embeds it)."""
    lines = ["| key | type | default | meaning |", "|---|---|---|---|"]
    for key, typ, default, doc in describe_schema(cls):
        shown = json.dumps(default) if not isinstance(default, str) else default
        lines.append(f"| `{key}` | {typ} | `{shown}` | {doc} |")
    return "\n".join(lines)

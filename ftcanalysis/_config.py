"""Validation of configuration tables against the parameter dataclasses.

The dataclasses are the schema: field types (float, int, bool, str, tuples of them, nested
dataclasses, tuples of dataclasses, and tables whose keys are only known at run time, such as the
registered controllers: a type with ``config_check(data, where)``, ``config_build(data)`` and an
instance method ``config_dict()``), and the metadata written by :func:`ftcanalysis.params.param`
(bounds, choices, length, required, TOML key). Problems are collected, not raised one at a time,
as ``(key, message)`` pairs; callers prefix the file name.
"""

import dataclasses
import difflib
import functools
import math
import re
import typing

__all__ = ["ConfigError", "check", "build", "rebuild", "to_dict", "merge", "parse_key", "set_key",
           "format_value", "line_safe", "to_toml", "describe_keys"]


class ConfigError(Exception):
    """Invalid user input; ``problems`` holds one line per problem (``source: key: message``)."""

    def __init__(self, problems):
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


def _key(f):
    return f.metadata.get("key", f.name)


#: Largest scenario or sweep file read (bytes): such files are a few kB.
MAX_FILE_BYTES = 4 * 2**20


def read_toml_file(path, missing):
    """``(dict, text)`` of a TOML file, with one-line errors naming it.

    Only a regular file of at most :data:`MAX_FILE_BYTES` is read (not ``/dev/zero``, not a
    FIFO that would block); nesting too deep for the parser is an error, not a traceback.
    ``missing`` is the message when the file does not exist.
    """
    import os
    import stat
    import tomllib

    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise ConfigError([f"{path}: {missing}"]) from None
    except OSError as exc:
        raise ConfigError([f"{path}: cannot be read ({exc.__class__.__name__})"]) from None
    if not stat.S_ISREG(info.st_mode):
        raise ConfigError([f"{path}: not a regular file"])
    if info.st_size > MAX_FILE_BYTES:
        raise ConfigError([f"{path}: {info.st_size} bytes; a scenario or sweep file may have "
                           f"at most {MAX_FILE_BYTES}"])
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
        text = raw.decode("utf-8")
        return tomllib.loads(text), text
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError([f"{path}: cannot be read ({exc.__class__.__name__})"]) from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError([f"{path}: not valid TOML ({exc})"]) from None
    except RecursionError:
        raise ConfigError([f"{path}: arrays or tables nested too deep"]) from None


def format_value(v):
    """Short printable form of a user value for error messages."""
    text = repr(v) if not isinstance(v, bool) else str(v).lower()
    return text if len(text) <= 60 else text[:57] + "..."


def _suggest(word, options):
    """``; did you mean 'x'?`` (the closest option) and the valid options of the table."""
    options = [str(o) for o in options]
    close = difflib.get_close_matches(str(word), options, n=1, cutoff=0.5)
    shown = ", ".join(options[:16]) + (", ..." if len(options) > 16 else "")
    valid = f" (valid: {shown})" if options else ""
    return (f"; did you mean '{close[0]}'?" if close else "") + valid


def line_safe(text):
    """``text`` for a one-line message: as is when printable, else JSON-quoted."""
    import json

    text = str(text)
    return text if text.isprintable() else json.dumps(text)


def _printable_key(key):
    """A key as it can appear in a one-line message (quoted when it has odd characters)."""
    key = str(key)
    if key and key.isprintable() and not any(c in key for c in ' ."[]'):
        return key
    import json

    return json.dumps(key)


def _join(where, key):
    key = _printable_key(key)
    return f"{where}.{key}" if where else key


@functools.cache
def _fields(cls):
    """Type hints and ``{TOML key: field}`` of dataclass ``cls`` (computed once per class)."""
    return typing.get_type_hints(cls), {_key(f): f for f in dataclasses.fields(cls)}


def check(cls, data, where="", require=False):
    """Problems of a (partial) table ``data`` for dataclass ``cls``.

    Parameters
    ----------
    cls : type
        A dataclass.
    data : object
        The parsed TOML table.
    where : str
        Key path of ``data`` (for messages).
    require : bool
        Whether fields marked ``required`` must be present.

    Returns
    -------
    list of (str, str)
        ``(key path, message)`` pairs.
    """
    if not isinstance(data, dict):
        return [(where, f"must be a table (got {format_value(data)})")]
    hints, by_key = _fields(cls)
    problems = []
    for key, value in data.items():
        path = _join(where, key)
        if key not in by_key:
            problems.append((path, "unknown key" + _suggest(key, by_key)))
            continue
        f = by_key[key]
        problems += _check_value(hints[f.name], f.metadata, value, path)
    if require:
        for key, f in by_key.items():
            if f.metadata.get("required") and key not in data:
                problems.append((_join(where, key), "missing required key"))
    return problems


def _check_value(tp, meta, value, path):
    if hasattr(tp, "config_check"):
        return tp.config_check(value, path)
    if dataclasses.is_dataclass(tp):
        return check(tp, value, path)
    if typing.get_origin(tp) is tuple:
        elem = typing.get_args(tp)[0]
        if not isinstance(value, list):
            return [(path, f"must be an array (got {format_value(value)})")]
        if dataclasses.is_dataclass(elem):
            problems = []
            for i, item in enumerate(value):
                problems += check(elem, item, f"{path}[{i}]", require=True)
            return problems
        length = meta.get("length")
        if length is not None and len(value) != length:
            return [(path, f"must have {length} elements (got {len(value)})")]
        problems = []
        for i, item in enumerate(value):
            problems += _check_scalar(elem, meta, item, f"{path}[{i}]")
        return problems
    return _check_scalar(tp, meta, value, path)


def _check_scalar(tp, meta, value, path):
    got = f"(got {format_value(value)})"
    if tp is bool:
        return [] if isinstance(value, bool) else [(path, f"must be true or false {got}")]
    if tp is str:
        if not isinstance(value, str):
            return [(path, f"must be a string {got}")]
        choices = meta.get("choices")
        if choices and value not in choices:
            return [(path, f"must be one of {', '.join(choices)} {got}"
                     + _suggest(value, choices))]
        return []
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            return [(path, f"must be an integer {got}")]
    elif isinstance(value, bool) or not isinstance(value, (int, float)):
        return [(path, f"must be a number {got}")]
    elif not math.isfinite(value):
        return [(path, f"must be a finite number {got}")]
    return [(path, msg + " " + got) for msg in _bound_problems(meta, value)]


def _bound_problems(meta, v):
    lo = ("ge", meta["ge"]) if "ge" in meta else ("gt", meta["gt"]) if "gt" in meta else None
    hi = ("le", meta["le"]) if "le" in meta else ("lt", meta["lt"]) if "lt" in meta else None
    ok_lo = lo is None or (v >= lo[1] if lo[0] == "ge" else v > lo[1])
    ok_hi = hi is None or (v <= hi[1] if hi[0] == "le" else v < hi[1])
    if ok_lo and ok_hi:
        return []
    if lo and hi:
        left = "[" if lo[0] == "ge" else "("
        right = "]" if hi[0] == "le" else ")"
        return [f"must be within {left}{lo[1]:g}, {hi[1]:g}{right}"]
    kind, bound = lo or hi
    sym = {"ge": ">=", "gt": ">", "le": "<=", "lt": "<"}[kind]
    return [f"must be {sym} {bound:g}"]


def build(cls, data):
    """Instance of ``cls`` from a table that :func:`check` accepted (missing keys: defaults)."""
    hints, fields = _fields(cls)
    kwargs = {}
    for key, f in fields.items():
        if key not in data:
            continue
        kwargs[f.name] = _build_value(hints[f.name], data[key])
    return cls(**kwargs)


def rebuild(obj, data, keys):
    """``obj`` (an instance of a dataclass that :func:`build` made) with the top-level ``keys``
    of its table ``data`` built again: what ``build(type(obj), data)`` gives when ``data``
    differs from ``obj``'s table in those keys only (each of them in ``data``)."""
    hints, fields = _fields(type(obj))
    return dataclasses.replace(obj, **{fields[key].name: _build_value(
        hints[fields[key].name], data[key]) for key in keys})


def _build_value(tp, value):
    if hasattr(tp, "config_build"):
        return tp.config_build(value)
    if dataclasses.is_dataclass(tp):
        return build(tp, value)
    if typing.get_origin(tp) is tuple:
        elem = typing.get_args(tp)[0]
        return tuple(_build_value(elem, v) for v in value)
    if tp is float:
        return float(value)
    return value


def to_dict(obj):
    """Nested TOML-shaped dict of a dataclass instance (tuples become lists)."""
    if hasattr(obj, "config_dict"):
        return obj.config_dict()
    if dataclasses.is_dataclass(obj):
        return {_key(f): to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple):
        return [to_dict(v) for v in obj]
    return obj


def merge(base, over):
    """``base`` updated by ``over``: tables merge key by key, everything else is replaced."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


_SEGMENT = re.compile(r"([A-Za-z_][A-Za-z0-9_\-]*)((?:\[\d+\])*)$")


def parse_key(text):
    """``"faults.rho[1]"`` -> ``["faults", "rho", 1]``; raises ``ValueError`` on bad syntax."""
    tokens = []
    for part in text.split("."):
        m = _SEGMENT.match(part)
        if not m:
            raise ValueError(f"not a key path (got {format_value(text)})")
        tokens.append(m.group(1))
        tokens.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return tokens


def _walk(data, tokens, create):
    node = data
    created = None          # the first table this walk creates, and the keys beside it
    try:
        for tok, following in zip(tokens[:-1], tokens[1:]):
            # a missing table may be created; a missing array may not
            if created is None and isinstance(node, dict) and tok not in node:
                created = (tok, list(node))
            node = _step(node, tok, create and not isinstance(following, int))
    except KeyError:
        if created is None:
            raise
        # the path went on inside a table that did not exist: the typo is that table's name
        name, beside = created
        raise KeyError(f"unknown key {_printable_key(name)}" + _suggest(name, beside)) from None
    return node


def _step(node, tok, create):
    if isinstance(tok, int):
        if not isinstance(node, list):
            raise KeyError("not an array")
        if tok >= len(node):
            raise KeyError(f"index out of range (length {len(node)})")
        return node[tok]
    if not isinstance(node, dict):
        raise KeyError("not a table")
    if tok not in node:
        if not create:
            raise KeyError(f"unknown key {_printable_key(tok)}" + _suggest(tok, node))
        node[tok] = {}
    return node[tok]


def set_key(data, tokens, value):
    """Set ``value`` at a parsed key path in nested dicts and lists (in place).

    Raises ``KeyError`` with a message when the path does not fit the data.
    """
    node = _walk(data, tokens, create=True)
    last = tokens[-1]
    if isinstance(last, int):
        _step(node, last, create=False)   # checks the index
    elif not isinstance(node, dict):
        raise KeyError("not a table")
    node[last] = value


_BARE = re.compile(r"^[A-Za-z0-9_\-]+$")


def _toml_key(key):
    return key if _BARE.match(key) else json_string(key)


def json_string(text):
    """A TOML basic string (JSON's escapes are valid TOML)."""
    import json

    return json.dumps(text, ensure_ascii=False)


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json_string(v)
    if isinstance(v, float):
        return "inf" if v == math.inf else "-inf" if v == -math.inf else "nan" if v != v \
            else repr(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return str(v)


def to_toml(data, prefix=""):
    """TOML text of a nested dict of scalars, arrays, tables and arrays of tables."""
    lines, tables, arrays = [], [], []
    for key, value in data.items():
        if isinstance(value, dict):
            tables.append((key, value))
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            arrays.append((key, value))
        else:
            lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
    out = "\n".join(lines)
    for key, value in tables:
        name = f"{prefix}{_toml_key(key)}"
        body = to_toml(value, name + ".")
        header = f"[{name}]"
        out += ("\n\n" if out else "") + header + ("\n" + body if body else "")
    for key, items in arrays:
        name = f"{prefix}{_toml_key(key)}"
        for item in items:
            out += ("\n\n" if out else "") + f"[[{name}]]\n" + to_toml(item, name + ".")
    return out


def describe_keys(cls, where=""):
    """Every key of a dataclass schema: dicts with ``key``, ``type``, ``unit``, ``default``,
    ``range`` and ``description``. Tables of dataclasses are walked (``trajectory.radius``),
    arrays of tables appear as ``disturbances[].channel``, and a type with ``config_keys(where)``
    lists its own keys (the registered controllers)."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        key, tp = _key(f), hints[f.name]
        path = _join(where, key)
        if hasattr(tp, "config_keys"):
            out += tp.config_keys(path)
        elif dataclasses.is_dataclass(tp):
            out += describe_keys(tp, path)
        elif typing.get_origin(tp) is tuple and dataclasses.is_dataclass(typing.get_args(tp)[0]):
            out += describe_keys(typing.get_args(tp)[0], path + "[]")
        else:
            out.append(_describe(f, tp, path))
    return out


def _describe(f, tp, path):
    meta = f.metadata
    if typing.get_origin(tp) is tuple:
        elem = typing.get_args(tp)[0]
        kind = f"array of {meta.get('length', '')} {elem.__name__}".replace("  ", " ")
    else:
        kind = tp.__name__
    default = f.default if f.default is not dataclasses.MISSING else None
    if isinstance(default, tuple):
        default = list(default)
    rules = [f"{sym} {meta[k]:g}" for k, sym in (("ge", ">="), ("gt", ">"), ("le", "<="),
                                                 ("lt", "<")) if k in meta]
    if meta.get("choices"):
        rules.append(" | ".join(meta["choices"]))
    if meta.get("required"):
        rules.append("required")
    return {"key": path, "type": kind, "unit": meta.get("unit", ""), "default": default,
            "range": ", ".join(rules), "description": meta.get("doc", "")}

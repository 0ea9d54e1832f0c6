"""The one config loader: a mapping (a TOML or YAML file) -> nested frozen dataclasses.

Every config in the stack (robot description and overlays, bus, controller, safety, estimator, twin plant, graph
files, node parameters, training configs) is filled by :func:`parse`, with one set of rules:

- an unknown key is refused, naming the file, the dotted key and the nearest known key (``did you mean``);
- a missing required key is refused, naming it;
- types are checked against the dataclass annotations: a bool is not a number, an int is a float, a list is a
  tuple, a mapping fills a nested dataclass (over its defaults, or over ``base``'s values);
- ranges from a field's ``metadata=bounds(...)`` are checked, and a ``__post_init__`` ValueError is reported with
  the file and key of the table it came from.

:func:`read` reads a file (``.toml``, ``.yaml``/``.yml``, ``.json``) and resolves ``extends = "parent"`` (a path
relative to the child): the child states only what changes; tables merge key by key, lists are replaced (a
loader may name keys whose lists of named tables, ``[{name: ...}, ...]``, merge entry by entry, ``drop: true``
removing one: a graph's ``nodes``; under a ``closed`` key a child may change entries but not add one: a robot's
``motors``), and ``unset = ["table.key"]`` takes a parent's key back to its default.
Stdlib plus PyYAML only: this is the bottom layer, it imports nothing of ours.
"""

from __future__ import annotations

import dataclasses
import difflib
import enum
import math
import tomllib
import types
import typing
from collections.abc import Collection, Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

T = TypeVar("T")

EXTENDS = "extends"
UNSET = "unset"
DROP = "drop"


class ConfigError(ValueError):
    """A config value is refused: ``source`` (the file), ``key`` (dotted path) and the reason are in the message."""

    def __init__(self, source: str, key: str, reason: str) -> None:
        self.source, self.key, self.reason = source, key, reason
        super().__init__(f"{source}: {key}: {reason}" if key else f"{source}: {reason}")


def bounds(ge: float | None = None, gt: float | None = None, le: float | None = None,
           lt: float | None = None) -> dict[str, Any]:
    """Field metadata for a range check: ``field(default=1, metadata=bounds(ge=1, le=255))`` (each element of a
    tuple is checked)."""
    return {"bounds": (ge, gt, le, lt)}


def did_you_mean(word: str, known: typing.Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the nearest known word, or '' when none is close."""
    near = difflib.get_close_matches(str(word), [str(k) for k in known], n=1, cutoff=0.6)
    return f" (did you mean {near[0]!r}?)" if near else ""


def check_keys(raw: Mapping[str, Any], known: typing.Iterable[str], source: str, key: str = "") -> None:
    """Refuse the first key of ``raw`` not in ``known``, naming the dotted key and the nearest known one."""
    known = list(known)
    for k in raw:
        if k not in known:
            raise ConfigError(source, _join(key, str(k)),
                              f"unknown key{did_you_mean(k, known)}; known: {', '.join(sorted(known))}")


def _join(key: str, sub: str) -> str:
    if not key:
        return sub
    return f"{key}{sub}" if sub.startswith("[") else f"{key}.{sub}"


def _item_key(key: str, i: int, value: Any) -> str:
    name = value.get("name") if isinstance(value, Mapping) else None
    return _join(key, f"[{name}]" if isinstance(name, str) else f"[{i}]")


def _type_name(hint: Any) -> str:
    return getattr(hint, "__name__", None) or str(hint).replace("typing.", "")


def _check_bounds(value: Any, spec: tuple[Any, ...], source: str, key: str) -> None:
    ge, gt, le, lt = spec
    for v in value if isinstance(value, tuple) else (value,):
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            continue
        if ((ge is not None and not v >= ge) or (gt is not None and not v > gt)
                or (le is not None and not v <= le) or (lt is not None and not v < lt)):
            parts = [f">= {ge}" if ge is not None else "", f"> {gt}" if gt is not None else "",
                     f"<= {le}" if le is not None else "", f"< {lt}" if lt is not None else ""]
            raise ConfigError(source, key, f"must be {' and '.join(p for p in parts if p)}, got {v!r}")


def coerce(hint: Any, value: Any, source: str, key: str, base: Any = None) -> Any:
    """``value`` checked (and converted: list -> tuple, int -> float, mapping -> dataclass) against ``hint``."""
    if hint is Any or hint is object:
        return value
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is typing.Union or origin is types.UnionType:
        if value is None:
            if type(None) in args:
                return None
            raise ConfigError(source, key, f"must be {_type_name(hint)}, got null")
        errors = []
        for arm in (a for a in args if a is not type(None)):
            try:
                return coerce(arm, value, source, key, base)
            except ConfigError as e:
                errors.append(e)
        if len(errors) == 1:
            raise errors[0]
        raise ConfigError(source, key, f"must be {_type_name(hint)}, got {value!r}")
    if origin is typing.Literal:
        if value not in args or isinstance(value, bool) != any(isinstance(a, bool) for a in args if a == value):
            raise ConfigError(source, key, f"must be one of {', '.join(repr(a) for a in args)}, got {value!r}"
                              f"{did_you_mean(value, [str(a) for a in args]) if isinstance(value, str) else ''}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(source, key, f"must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(source, key, f"must be finite, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(source, key, f"must be an integer, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(source, key, f"must be true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(source, key, f"must be a string, got {value!r}")
        return value
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        try:
            return hint(value)
        except ValueError:
            raise ConfigError(source, key, f"must be one of {[m.value for m in hint]}, got {value!r}") from None
    if origin is tuple or hint is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(source, key, f"must be a list, got {value!r}")
        if not args:
            return tuple(value)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(coerce(args[0], v, source, _item_key(key, i, v)) for i, v in enumerate(value))
        if len(args) != len(value):
            raise ConfigError(source, key, f"must have {len(args)} items, got {len(value)}")
        return tuple(coerce(a, v, source, _item_key(key, i, v)) for i, (a, v) in enumerate(zip(args, value)))
    if origin in (dict, Mapping) or hint in (dict, Mapping) or origin is typing.Mapping:
        if not isinstance(value, Mapping):
            raise ConfigError(source, key, f"must be a table/mapping, got {value!r}")
        if len(args) != 2:
            return dict(value)
        return {coerce(args[0], k, source, _join(key, str(k))): coerce(args[1], v, source, _join(key, str(k)))
                for k, v in value.items()}
    if dataclasses.is_dataclass(hint):
        if isinstance(value, hint):
            return value
        return parse(hint, value, source, key, base)
    if isinstance(hint, type):
        if not isinstance(value, hint):
            raise ConfigError(source, key, f"must be {_type_name(hint)}, got {value!r}")
        return value
    return value


def parse(cls: type[T], raw: Mapping[str, Any] | None, source: str = "<config>", key: str = "",
          base: T | None = None) -> T:
    """An instance of the dataclass ``cls`` from ``raw``: unknown/missing keys, wrong types and ranges refused.

    ``base``: an instance whose values stand in for the missing keys (nested tables merge over its tables).
    Raises ConfigError (a ValueError) naming ``source`` and the dotted key.
    """
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    if raw is None:
        raw = {}
    if not isinstance(raw, Mapping):
        raise ConfigError(source, key, f"must be a table/mapping, got {raw!r}")
    hints = typing.get_type_hints(cls)
    flds = {f.name: f for f in dataclasses.fields(cls) if f.init}
    check_keys(raw, flds, source, key)
    values: dict[str, Any] = {}
    for name, f in flds.items():
        sub = _join(key, name)
        inner_base = getattr(base, name) if base is not None else None
        if name in raw:
            v = coerce(hints[name], raw[name], source, sub,
                       inner_base if dataclasses.is_dataclass(inner_base) else None)
            if "bounds" in f.metadata:
                _check_bounds(v, f.metadata["bounds"], source, sub)
            values[name] = v
        elif base is not None:
            values[name] = inner_base
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(source, sub, "missing")
    try:
        return cls(**values)
    except ConfigError:
        raise
    except (ValueError, TypeError) as e:
        raise ConfigError(source, key or cls.__name__, str(e)) from None


def check_partial(cls: type, raw: Any, source: str = "<config>", key: str = "") -> None:
    """Check an overlay (a part of a ``cls`` mapping): its keys known and its values typed, nothing required;
    lists of tables are checked entry by entry. Raises ConfigError naming ``source`` and the key."""
    if not isinstance(raw, Mapping):
        raise ConfigError(source, key, f"must be a table/mapping, got {raw!r}")
    hints = typing.get_type_hints(cls)
    flds = {f.name: f for f in dataclasses.fields(cls) if f.init}
    check_keys(raw, flds, source, key)
    for name, value in raw.items():
        hint, sub = hints[name], _join(key, name)
        origin, args = typing.get_origin(hint), typing.get_args(hint)
        if dataclasses.is_dataclass(hint):
            check_partial(hint, value, source, sub)
        elif origin is tuple and len(args) == 2 and args[1] is Ellipsis and dataclasses.is_dataclass(args[0]):
            if not isinstance(value, (list, tuple)):
                raise ConfigError(source, sub, f"must be a list, got {value!r}")
            for i, item in enumerate(value):
                check_partial(args[0], item, source, _item_key(sub, i, item))
        elif origin in (dict, Mapping) and len(args) == 2 and dataclasses.is_dataclass(args[1]):
            if not isinstance(value, Mapping):
                raise ConfigError(source, sub, f"must be a table/mapping, got {value!r}")
            for k, v in value.items():
                check_partial(args[1], v, source, _join(sub, str(k)))
        else:
            v = coerce(hint, value, source, sub)
            if "bounds" in flds[name].metadata:
                _check_bounds(v, flds[name].metadata["bounds"], source, sub)


# ------------------------------------------------------------------------------------------------ files


def read_plain(path: str | Path) -> dict[str, Any]:
    """The top-level mapping of one TOML/YAML/JSON file (no ``extends``); ConfigError for a bad file,
    FileNotFoundError for a missing one."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError(str(p), "", "is a directory, not a config file")
    if not p.exists():
        raise FileNotFoundError(f"no config file {p}")
    try:
        if p.suffix == ".toml":
            with p.open("rb") as fh:
                data: Any = tomllib.load(fh)
        else:
            data = yaml.safe_load(p.read_text())
    except (tomllib.TOMLDecodeError, yaml.YAMLError, UnicodeDecodeError) as e:
        raise ConfigError(str(p), "", f"not valid {p.suffix.lstrip('.').upper() or 'YAML'}: {e}") from None
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ConfigError(str(p), "", "must be a mapping at the top level")
    return dict(data)


def read(path: str | Path, by_name: Collection[str] = (), _seen: tuple[Path, ...] = (),
         closed: Collection[str] = ()) -> dict[str, Any]:
    """A file's mapping with its ``extends`` chain resolved: the parent first, the child merged over it (see
    :func:`merge`; ``by_name``: the keys whose lists of named tables merge entry by entry, ``closed``: those of
    them whose entries a child may not add to), then the child's ``unset = ["table.key", ...]`` removed (a key the
    parent sets and the child wants at its default)."""
    p = Path(path)
    raw = read_plain(p)
    parent = raw.pop(EXTENDS, None)
    unset = raw.pop(UNSET, [])
    if parent is None:
        if unset:
            raise ConfigError(str(p), UNSET, "only a file that extends another can unset its keys")
        return raw
    if not isinstance(parent, str) or not parent:
        raise ConfigError(str(p), EXTENDS, f"must be a file path (relative to this file), got {parent!r}")
    if not isinstance(unset, list) or not all(isinstance(u, str) and u for u in unset):
        raise ConfigError(str(p), UNSET, f"must be a list of dotted keys, got {unset!r}")
    pp = (p.parent / parent).resolve()
    if pp in _seen or pp == p.resolve():
        raise ConfigError(str(p), EXTENDS, f"{parent!r} extends itself (a cycle)")
    if not pp.exists():
        raise ConfigError(str(p), EXTENDS, f"no file {pp}")
    out = merge(read(pp, by_name, (*_seen, p.resolve()), closed), raw, str(p), by_name=by_name, closed=closed)
    for dotted in unset:
        *tables, last = dotted.split(".")
        node: Any = out
        for t in tables:
            node = node.get(t) if isinstance(node, Mapping) else None
        if not isinstance(node, dict) or last not in node:
            raise ConfigError(str(p), UNSET, f"{dotted!r} is not set by {parent!r}")
        del node[last]
    return out


def _named(items: Any) -> bool:
    return isinstance(items, list) and all(isinstance(x, Mapping) and isinstance(x.get("name"), str) for x in items)


def merge(base: Mapping[str, Any], over: Mapping[str, Any], source: str = "<override>", key: str = "",
          by_name: Collection[str] = (), closed: Collection[str] = ()) -> dict[str, Any]:
    """``over`` merged into ``base``: tables key by key; under a key named in ``by_name`` a list of named tables
    entry by entry (``drop: true`` removes an entry, a new name is appended: under a ``closed`` key neither, a
    new or dropped name is refused naming it); anything else replaced."""
    out = dict(base)
    for k, v in over.items():
        sub = _join(key, str(k))
        old = out.get(k)
        if isinstance(v, Mapping) and isinstance(old, Mapping):
            out[k] = merge(old, v, source, sub, by_name, closed)
        elif k in closed and isinstance(v, list) and _named(old) and old:
            order = [x["name"] for x in old]
            entries = {x["name"]: dict(x) for x in old}
            for i, item in enumerate(v):
                name = item.get("name") if isinstance(item, Mapping) else None
                if name not in entries:
                    raise ConfigError(source, _item_key(sub, i, item),
                                      f"no such entry to change{did_you_mean(name, order) if name else ' (no name)'};"
                                      f" known: {', '.join(order)}")
                entries[name] = merge(entries[name], item, source, _join(sub, f"[{name}]"), by_name, closed)
            out[k] = [entries[n] for n in order]
        elif k in by_name and _named(v) and _named(old) and old:
            entries = {x["name"]: dict(x) for x in old}
            order = [x["name"] for x in old]
            for item in v:
                name = item["name"]
                if item.get(DROP) is True:
                    if name not in entries:
                        raise ConfigError(source, _join(sub, f"[{name}]"),
                                          f"drops an entry the parent does not have{did_you_mean(name, order)}")
                    del entries[name]
                    order.remove(name)
                elif name in entries:
                    entries[name] = merge(entries[name], item, source, _join(sub, f"[{name}]"), by_name, closed)
                else:
                    entries[name] = dict(item)
                    order.append(name)
            out[k] = [entries[n] for n in order]
        else:
            out[k] = v
    return out


def load(cls: type[T], path: str | Path, key: str = "", base: T | None = None, by_name: Collection[str] = (),
         closed: Collection[str] = ()) -> T:
    """``parse(cls, read(path))``: a dataclass from a file, its ``extends`` resolved, errors naming the file."""
    return parse(cls, read(path, by_name, closed=closed), str(path), key, base)

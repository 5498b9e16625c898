"""One typed ``from_dict`` for the project's config dataclasses.

:func:`from_dict` builds a config dataclass from a (JSON or TOML) dict: nested configs and
tuples are restored, unknown keys are rejected with the list of valid ones, and every
value is checked against the type its field declares (scalars, tuples of them, ``X |
None``) with one message naming the class, the field and what was expected; the
dataclass's own ``__post_init__`` then checks ranges. :func:`read_toml` reads the files
those dicts come from (task, robot and world files). It imports nothing of sanet.
"""

from __future__ import annotations

import dataclasses
import os
import types
import typing
from pathlib import Path
from typing import Any

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

VERSION_KEY = "config_version"


def read_toml(path: str | os.PathLike, what: str) -> dict[str, Any]:
    """The TOML file at ``path`` as a dict; a missing file is a FileNotFoundError and a bad
    one a ValueError, each one line naming the file (``what``: e.g. ``"robot file"``)."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such {what}") from None
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path}: not a valid TOML file ({e})") from None


def from_dict(cls: type, values: dict[str, Any]) -> Any:
    """Build config dataclass ``cls`` from a (JSON) dict: nested configs and tuples restored,
    unknown keys rejected with the list of valid ones, each value checked against its
    field's type. A class with ``MIGRATIONS`` (a tuple of functions, the ``i``-th turning a
    version-``i`` dict into a version-``i + 1`` one) reads older dicts through them: a
    dict's version is its ``config_version`` key (absent: 0), and :func:`to_dict` writes
    the current one (``len(MIGRATIONS)``)."""
    values = dict(values)
    migrations = getattr(cls, "MIGRATIONS", ())
    version = values.pop(VERSION_KEY, 0)
    if not isinstance(version, int) or not 0 <= version <= len(migrations):
        raise ValueError(
            f"{cls.__name__}: {VERSION_KEY} {version!r} is not one this version of sanet "
            f"reads (0..{len(migrations)})"
        )
    for migrate in migrations[version:]:
        values = migrate(values)
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(values) - names
    if unknown:
        raise ValueError(
            f"{cls.__name__}: unknown option(s) {sorted(unknown)}; valid: {sorted(names)}"
        )
    missing = [
        f.name
        for f in dataclasses.fields(cls)
        if f.init
        and f.name not in values
        and f.default is dataclasses.MISSING
        and f.default_factory is dataclasses.MISSING
    ]
    if missing:
        raise ValueError(f"{cls.__name__}: missing {', '.join(missing)}")
    kwargs = {}
    for key, v in values.items():
        hint = hints[key]
        v = _coerce(v, hint)
        if not _fits(v, hint):
            raise ValueError(f"{cls.__name__}.{key}: expected {_describe(hint)}, got {v!r}")
        kwargs[key] = v
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as e:
        msg = str(e)
        raise ValueError(
            msg if msg.startswith(cls.__name__) else f"{cls.__name__}: {msg}"
        ) from None


def to_dict(cfg: Any) -> dict[str, Any]:
    """A config dataclass as a JSON-ready dict (tuples as lists), with its version when its
    class has ``MIGRATIONS``, nested configs likewise."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cfg):
        out[f.name] = _plain(getattr(cfg, f.name))
    if hasattr(type(cfg), "MIGRATIONS"):
        out[VERSION_KEY] = len(type(cfg).MIGRATIONS)
    return out


def _plain(v: Any) -> Any:
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return to_dict(v)
    if isinstance(v, tuple | list):
        return [_plain(x) for x in v]
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    return v


def _coerce(v: Any, hint: Any) -> Any:
    """JSON's lists back to the tuples and nested configs a field declares."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if dataclasses.is_dataclass(hint) and isinstance(v, dict):
        return from_dict(hint, v)
    if origin is tuple and isinstance(v, list | tuple):
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(x, args[0]) for x in v)
        if len(args) == len(v):
            return tuple(_coerce(x, a) for x, a in zip(v, args, strict=True))
        return tuple(tuple(x) if isinstance(x, list) else x for x in v)
    if origin in (typing.Union, types.UnionType):
        for a in args:
            c = _coerce(v, a)
            if c is not v and _fits(c, a):
                return c
    return v


_SCALARS = {int: "an integer", float: "a number", bool: "true or false", str: "a string"}


def _fits(v: Any, hint: Any) -> bool:
    """Whether ``v`` (from JSON or a config) has the type a config field declares.

    Checked: the scalar types, tuples of them and ``X | None``; anything else passes (its
    dataclass validates it)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint in _SCALARS:
        if isinstance(v, bool):
            return hint is bool
        return isinstance(v, float | int) if hint is float else isinstance(v, hint)
    if origin is tuple:
        if not isinstance(v, tuple):
            return False
        if len(args) == 2 and args[1] is Ellipsis:
            return all(_fits(x, args[0]) for x in v)
        return len(v) == len(args) and all(_fits(x, a) for x, a in zip(v, args, strict=True))
    if origin in (typing.Union, types.UnionType):
        return any(_fits(v, a) for a in args)
    return not (dataclasses.is_dataclass(hint) and isinstance(v, str | int | float | list))


def _plural(hint: Any) -> str:
    return _describe(hint).removeprefix("an ").removeprefix("a ") + "s"


def _describe(hint: Any) -> str:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint in _SCALARS:
        return _SCALARS[hint]
    if hint is type(None):
        return "null"
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_plural(args[0])}"
        if len(set(args)) == 1:
            return f"a list of {len(args)} {_plural(args[0])}"
        return f"a list of {len(args)} ({', '.join(_describe(a) for a in args)})"
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_describe(a) for a in args)
    if dataclasses.is_dataclass(hint):
        return f"an object of {hint.__name__} fields"
    return str(hint)

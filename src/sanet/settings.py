"""One typed ``from_dict`` for the project's config dataclasses.

:func:`from_dict` builds a config dataclass from a (JSON or TOML) dict: nested configs and
tuples are restored, unknown keys are rejected with the list of valid ones, and every
value is checked against the type its field declares (scalars, tuples of them, ``X |
None``) with one message naming the class, the field and what was expected; the
dataclass's own ``__post_init__`` then checks ranges. It imports nothing of sanet.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any


def from_dict(cls: type, values: dict[str, Any]) -> Any:
    """Build config dataclass ``cls`` from a (JSON) dict: nested configs and tuples restored,
    unknown keys rejected with the list of valid ones."""
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(values) - names
    if unknown:
        raise ValueError(
            f"{cls.__name__}: unknown option(s) {sorted(unknown)}; valid: {sorted(names)}"
        )
    kwargs = {}
    for key, v in values.items():
        hint = hints[key]
        if dataclasses.is_dataclass(hint) and isinstance(v, dict):
            v = from_dict(hint, v)
        elif typing.get_origin(hint) is tuple and isinstance(v, (list, tuple)):
            v = tuple(tuple(x) if isinstance(x, list) else x for x in v)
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

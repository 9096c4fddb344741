"""Parameters read by their declared types: the one parser behind ``-p name=value`` (CLI), ``make_estimator``
and ``imubench.evaluate(params=...)`` (Python) and the environments' options (``gym.make(...,
use_magnetometer="no")``).

A value's type is the type its constructor declares: the annotation where it resolves to ``bool``, ``int``,
``float``, ``str`` or a tuple (``X | None`` allowed), else the type of the default. Text is parsed for that type
(``"False"``, ``"no"``, ``"off"`` and ``"0"`` are false; ``"3"`` is an int) and anything that does not parse is
refused with a :class:`~imubench.errors.ParameterError` naming the parameter, the value and what was expected —
never taken as truthy text. A parameter without a declared type keeps the old reading: JSON where the text is
JSON (numbers, lists, ``true``), else the text.
"""

from __future__ import annotations

import inspect
import json
import types
import typing
from collections.abc import Callable, Iterable
from typing import Any

from imubench.errors import ParameterError

_TRUE = frozenset({"true", "yes", "on", "1"})
_FALSE = frozenset({"false", "no", "off", "0"})
_NONE = frozenset({"none", "null"})
SCALARS: tuple[type, ...] = (bool, int, float, str, tuple)


def parse_bool(value: Any, what: str) -> bool:
    """``value`` as a bool: a bool, 0/1, or text true/false, yes/no, on/off, 1/0 (any case); else refused."""
    if isinstance(value, bool):
        return value
    if isinstance(value, int) and value in (0, 1):
        return bool(value)
    if isinstance(value, str) and value.strip().lower() in _TRUE | _FALSE:
        return value.strip().lower() in _TRUE
    raise ParameterError(f"{what} expects true or false (also yes/no, on/off, 1/0), got {value!r}")


def _parse_int(value: Any, what: str) -> int:
    if isinstance(value, bool):
        raise ParameterError(f"{what} expects an integer, got the boolean {value!r}")
    if isinstance(value, int):
        return value
    if isinstance(value, float) and value.is_integer():
        return int(value)
    if isinstance(value, str):
        try:
            return int(value.strip())
        except ValueError:
            pass
    raise ParameterError(f"{what} expects an integer, got {value!r}")


def _parse_float(value: Any, what: str) -> float:
    if isinstance(value, bool):
        raise ParameterError(f"{what} expects a number, got the boolean {value!r}")
    if isinstance(value, int | float):
        return float(value)
    if isinstance(value, str):
        try:
            return float(value.strip())
        except ValueError:
            pass
    raise ParameterError(f"{what} expects a number, got {value!r}")


def _parse_tuple(value: Any, what: str) -> tuple[Any, ...]:
    if isinstance(value, tuple | list):
        return tuple(value)
    if isinstance(value, str):
        try:
            parsed = json.loads(value)
        except json.JSONDecodeError:
            parsed = None
        if isinstance(parsed, list):
            return tuple(parsed)
    raise ParameterError(f"{what} expects a list such as [1, 2, 3], got {value!r}")


def _untyped(value: Any) -> Any:
    """The old reading of a value with no declared type: JSON where it parses, else the text."""
    if not isinstance(value, str):
        return value
    try:
        parsed = json.loads(value)
    except json.JSONDecodeError:
        return value
    return tuple(parsed) if isinstance(parsed, list) else parsed


def parse_as(kind: type | None, value: Any, what: str, optional: bool = False) -> Any:
    """``value`` read as ``kind`` (one of :data:`SCALARS`, or None for no declared type)."""
    if optional and (value is None or (isinstance(value, str) and value.strip().lower() in _NONE)):
        return None
    if kind is bool:
        return parse_bool(value, what)
    if kind is int:
        return _parse_int(value, what)
    if kind is float:
        return _parse_float(value, what)
    if kind is tuple:
        return _parse_tuple(value, what)
    if kind is str:
        return value  # text stays text; a non-text value is the constructor's to judge
    return _untyped(value)


def declared_type(parameter: inspect.Parameter, hints: dict[str, Any]) -> tuple[type | None, bool]:
    """``(type, optional)`` a constructor parameter declares (see the module docstring); ``(None, True)``
    when it declares none that this parser reads."""
    hint = hints.get(parameter.name, inspect.Parameter.empty)
    optional = parameter.default is None
    if hint is not inspect.Parameter.empty:
        args = typing.get_args(hint) if typing.get_origin(hint) in (typing.Union, types.UnionType) else (hint,)
        optional = optional or type(None) in args
        for arg in args:
            base = typing.get_origin(arg) or arg
            if base in SCALARS:
                return base, optional
            if base is list:
                return tuple, optional
    default = parameter.default
    if default is not inspect.Parameter.empty and default is not None:
        for kind in SCALARS:  # bool before int: True is an int too
            if isinstance(default, kind):
                return kind, optional
    return None, True


def _hints(factory: Callable[..., Any]) -> dict[str, Any]:
    target = factory.__init__ if inspect.isclass(factory) else factory  # type: ignore[misc]
    try:
        return typing.get_type_hints(target)
    except Exception:  # noqa: BLE001 - an annotation that does not resolve leaves the default's type
        return {}


def coerce_parameters(owner: str, factory: Callable[..., Any], parameters: Iterable[inspect.Parameter],
                      values: dict[str, Any]) -> dict[str, Any]:  # fmt: skip
    """``values`` read by the types ``factory``'s ``parameters`` declare (unknown names pass through for the
    caller to refuse); ``owner`` names the estimator or environment in the error."""
    declared = {p.name: p for p in parameters}
    hints = _hints(factory)
    out = {}
    for name, value in values.items():
        p = declared.get(name)
        if p is None:
            out[name] = value
            continue
        kind, optional = declared_type(p, hints)
        out[name] = parse_as(kind, value, f"parameter {name!r} of {owner}", optional=optional)
    return out

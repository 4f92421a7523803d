"""The one loader of TOML sections into configuration dataclasses (pipeline stages, training).

A section is checked against its dataclass: every key must be a field, every value must have
the field's annotated type (``int`` is accepted for ``float``, a list for a tuple, ``"none"`` for
``None`` where the field may be None), nested tables build nested dataclasses. Errors are one
:class:`~biofatigue.errors.ValidationError` naming the dotted key and, where found, the file's line.
"""

from __future__ import annotations

import dataclasses
import re
import tomllib
import types
import typing
from os import PathLike
from pathlib import Path
from typing import Any

from biofatigue.errors import ValidationError


def read_toml(path: str | PathLike, *, what: str) -> tuple[dict[str, Any], str]:
    """Read a TOML file: ``(data, text)`` (the text for :func:`line_locator`).

    The one reader of biofatigue's TOML files (pipeline and demo declarations, training
    configurations); :func:`build_params` turns their tables into configuration dataclasses.

    Parameters
    ----------
    path
        The file.
    what
        What the file is, for messages (``training configuration``).

    Returns
    -------
    data, text
        The parsed tables and the file's text.

    Raises
    ------
    ValidationError
        A missing or unreadable file, or text that is not TOML (with the line TOML names).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ValidationError(f"{what} not found", path=path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValidationError(f"cannot read the {what}: {exc}", path=path) from None
    try:
        return tomllib.loads(text), text
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"line (\d+)", str(exc))
        raise ValidationError(f"not valid TOML: {exc}", path=path,
                              line=int(m.group(1)) if m else None) from None


def _type_name(hint: Any) -> str:
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in typing.get_args(hint))
    if origin is dict:
        return f"a table of {_type_name(typing.get_args(hint)[1]) if typing.get_args(hint) else 'values'}"
    if origin in (tuple, list):
        args = typing.get_args(hint)
        if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_type_name(args[0])}"
        if origin is tuple:
            return f"a list of {len(args)} ({', '.join(_type_name(a) for a in args)})"
        return f"a list of {_type_name(args[0]) if args else 'values'}"
    if hint is type(None):
        return "none (omit the key or use \"none\")"
    if dataclasses.is_dataclass(hint):
        return f"a table of {hint.__name__} keys"
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string"}.get(hint, str(hint))


#: Type names of the training configuration's messages.
_SHORT_NAMES = {int: "integer", float: "number", bool: "boolean", str: "string"}


def describe(value: Any) -> str:
    kind = {bool: "boolean", int: "integer", float: "number", str: "string", list: "list",
            dict: "table"}.get(type(value), type(value).__name__)
    return f"{kind} {value!r}"


class _Mismatch(Exception):
    pass


def _coerce(value: Any, hint: Any, where: str, locate, base: Any = None, check=None,
            context: str | None = None) -> Any:
    """Check ``value`` (from TOML) against the annotation ``hint``; return the Python value."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(hint)
        if type(None) in args and (value is None or (isinstance(value, str) and value.lower() == "none")):
            return None
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, where, locate)
            except _Mismatch:
                continue
            except ValidationError:
                if len([a for a in args if a is not type(None)]) == 1:
                    raise
        raise _Mismatch
    if dataclasses.is_dataclass(hint):
        if not isinstance(value, dict) and context is None:
            raise _Mismatch
        return build_params(hint, value, where, locate, base=base, check=check, context=context)
    if origin is dict:
        if not isinstance(value, dict):
            raise _Mismatch
        key_type, value_type = typing.get_args(hint) or (str, Any)
        return {str(k): _coerce(v, value_type, f"{where}.{k}", locate) for k, v in value.items()}
    if origin in (tuple, list):
        if not isinstance(value, list):
            raise _Mismatch
        args = typing.get_args(hint)
        if origin is tuple and not (len(args) == 2 and args[1] is Ellipsis):
            if len(value) != len(args):
                raise _Mismatch
            return tuple(_coerce(v, a, where, locate) for v, a in zip(value, args))
        inner = args[0] if args else Any
        items = [_coerce(v, inner, where, locate) for v in value]
        return tuple(items) if origin is tuple else items
    if hint is Any:
        return value
    if hint is bool:
        if isinstance(value, bool):
            return value
        raise _Mismatch
    if hint is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise _Mismatch
    if hint is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise _Mismatch
    if hint is str:
        if isinstance(value, str):
            return value
        raise _Mismatch
    raise _Mismatch


def build_params(cls: type, table: dict[str, Any], where: str, locate=lambda key: None, *,
                 base: Any = None, check=None, context: str | None = None) -> Any:
    """Instantiate the dataclass ``cls`` from a TOML table, checking keys and types.

    The one loader of a TOML section into its configuration dataclass (pipeline stages,
    training): unknown keys and values of the wrong type (against the field's annotation) are
    errors naming the dotted key and, where ``locate`` finds it, the file's line.

    Parameters
    ----------
    cls
        The configuration dataclass (its defaults fill absent keys).
    table
        The TOML table (without reserved keys).
    where
        Dotted location for messages, e.g. ``stages.id``; ``""`` for the file's top level.
    locate
        ``key -> (path, line)`` for messages, or None.
    base
        An instance whose values fill absent keys instead of the defaults (nested tables take
        the matching field of ``base``).
    check
        ``check(obj, where)`` called on every instance built (nested ones first), after the
        instance's own ``validate()`` method where it has one.
    context
        What the file is (``training configuration``): the messages then say "unknown key in
        <context>" / "wrong type in <context>" with the dotted key as the column, as the
        training configuration's messages always have; None: the pipeline's wording.

    Returns
    -------
    object
        The instance of ``cls``.

    Raises
    ------
    ValidationError
        An unknown key, a value of the wrong type, or what ``validate``/``check`` refuse.
    """
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    values = {}
    if not isinstance(table, dict):
        path, line = locate(where) or (None, None)
        if context is not None:
            raise ValidationError(f"expected a table in {context}", path=path, line=line,
                                  column=where or "<root>", expected="table", actual=type(table).__name__)
        raise ValidationError(f"expected a table for [{where or '<root>'}]", path=path, line=line,
                              column=where or "<root>", expected="a table", actual=describe(table))
    for key, value in table.items():
        dotted = f"{where}.{key}" if where else key
        path, line = locate(dotted) or (None, None)
        if key not in fields and context is not None:
            raise ValidationError(f"unknown key in {context}", path=path, line=line, column=dotted,
                                  expected=f"one of {sorted(fields)}", actual=key)
        if key not in fields:
            raise ValidationError(f"unknown key '{key}' in [{where or '<root>'}]", path=path, line=line,
                                  column=dotted, expected=f"one of {sorted(fields)}",
                                  actual=key)
        try:
            values[key] = _coerce(value, hints[key], dotted, locate,
                                  base=getattr(base, key, None) if base is not None else None, check=check,
                                  context=context)
        except _Mismatch:
            if context is not None:
                raise ValidationError(f"wrong type in {context}", path=path, line=line, column=dotted,
                                      expected=_SHORT_NAMES.get(hints[key], _type_name(hints[key])),
                                      actual=f"{type(value).__name__} {value!r}") from None
            raise ValidationError(f"wrong type for '{dotted}'", path=path, line=line,
                                  column=dotted, expected=_type_name(hints[key]),
                                  actual=describe(value)) from None
    try:
        obj = dataclasses.replace(base, **values) if base is not None else cls(**values)
        own = getattr(obj, "validate", None)
        if callable(own):
            own()
    except (TypeError, ValueError) as exc:
        if isinstance(exc, ValidationError):
            raise _in_file(exc, where, locate) from None
        path, line = locate(where) or (None, None)
        raise ValidationError(f"invalid parameters in [{where}]: {exc}", path=path, line=line,
                              column=where) from None
    if check is not None:
        check(obj, where)
    return obj


def _in_file(exc: ValidationError, where: str, locate) -> ValidationError:
    """A configuration class's own refusal (``__post_init__``/``validate``, which know the field
    but not the file) with the file, the line and the dotted key added."""
    if exc.path is not None:
        return exc
    column = exc.column or ""
    dotted = column if not where or column.startswith(f"{where}.") or column == where else (
        f"{where}.{column}" if column else where)
    path, line = locate(dotted) or locate(where) or (None, None)
    return ValidationError(exc.reason, path=path, line=line, column=dotted or None,
                           expected=exc.expected, actual=exc.actual)


def line_locator(text: str, path: str | None):
    """``'stages.ik.accuracy' -> (path, line)`` by scanning the TOML text (tomllib has no positions)."""
    lines = text.splitlines()
    header = re.compile(r"^\s*\[\s*([^\]]+?)\s*\]\s*(#.*)?$")
    key_re = re.compile(r"^\s*([A-Za-z0-9_\-\"']+)\s*=")

    def locate(dotted: str):
        section, _, key = dotted.rpartition(".")
        current = ""  # keys before the first [table] are top-level keys
        for i, line in enumerate(lines, start=1):
            m = header.match(line)
            if m:
                current = m.group(1).replace('"', "").replace("'", "")
                if current == dotted:
                    return path, i
                continue
            k = key_re.match(line)
            if k and (current or "") == section and k.group(1).strip("\"'") == key:
                return path, i
        return path, None

    return locate

"""Plain option and argument values (str, int, float, Path and lists of them), converted by the CLI.

typer 0.29 converts every value that is not a flag through a pydantic ``TypeAdapter``: the first
command line that has one imports pydantic, which costs more CPU than ``aicbba scenario validate``
itself (``python benchmarks/bench_startup.py``). typer 0.28 converts with its vendored click types.
The commands declare values of these few plain types only, and :func:`convert_plain_values` makes
their parameters convert the way click does, on every typer version: the same values accepted, the
same ``Invalid value for '--delay': 'x' is not a valid int.`` messages. typer still declares,
parses, documents and completes them. A parameter of any other type, or with a setting that changes
its conversion (``min=``, ``exists=``, ``parser=`` ...), stays typer's.
"""

from __future__ import annotations

import inspect
import os
import types
import typing
from pathlib import Path
from typing import Any

import typer.models
from typer._click import Command, Context, Parameter  # typer vendors click (0.28 on)
from typer._click.exceptions import BadParameter, MissingParameter

#: The item types converted here.
PLAIN: tuple[type, ...] = (str, int, float, Path)

#: Settings of ``typer.Option``/``typer.Argument`` that change a value's conversion, at their
#: neutral value (the one the declaration has when it does not name them).
NEUTRAL: dict[str, Any] = {
    "parser": None,
    "click_type": None,
    "min": None,
    "max": None,
    "clamp": False,
    "count": False,
    "formats": None,
    "mode": None,
    "exists": False,
    "file_okay": True,
    "dir_okay": True,
    "writable": False,
    "readable": True,
    "resolve_path": False,
    "allow_dash": False,
    "path_type": None,
    "prompt": False,
}


def plain_type(annotation: Any) -> tuple[type, bool] | None:
    """``(item type, is a list)`` for ``T``, ``T | None``, ``list[T]`` or ``list[T] | None`` with T
    in :data:`PLAIN`; None for any other annotation."""
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        rest = [a for a in typing.get_args(annotation) if a is not type(None)]
        if len(rest) != 1:
            return None
        annotation = rest[0]
    is_list = typing.get_origin(annotation) is list
    if is_list:
        (annotation,) = typing.get_args(annotation) or (None,)
    return (annotation, is_list) if annotation in PLAIN else None


def _declared(fn: Any) -> dict[str, tuple[type, bool]]:
    """The plain parameters of the command function ``fn``: name -> (item type, is a list)."""
    try:
        hints = typing.get_type_hints(fn, include_extras=True)
    except Exception:  # an annotation that does not evaluate here: leave the command to typer
        return {}
    defaults = {name: p.default for name, p in inspect.signature(fn).parameters.items()}
    plain = {}
    for name, hint in hints.items():
        metadata: tuple[Any, ...] = ()
        if typing.get_origin(hint) in (typing.Union, types.UnionType):  # Python 3.10 wraps a None
            args = [a for a in typing.get_args(hint) if a is not type(None)]  # default's Annotated in Optional
            if len(args) == 1 and typing.get_origin(args[0]) is typing.Annotated:
                hint = args[0]
        if typing.get_origin(hint) is typing.Annotated:
            hint, *rest = typing.get_args(hint)
            metadata = tuple(rest)
        infos = [m for m in (*metadata, defaults.get(name)) if isinstance(m, typer.models.ParameterInfo)]
        if infos and any(getattr(infos[0], k, v) != v for k, v in NEUTRAL.items()):
            continue
        kind = plain_type(hint)
        if kind is not None:
            plain[name] = kind
    return plain


def convert_plain_values(cmd: Command) -> Command:
    """``cmd`` (and its subcommands) with each plain parameter and each flag (``--help`` included)
    converted by :class:`PlainValue`."""
    declared = _declared(inspect.unwrap(cmd.callback)) if cmd.callback is not None else {}
    for p in [*cmd.params, cmd.get_help_option(Context(cmd))]:
        if p is None or convert_flag(p):
            continue
        kind = declared.get(p.name or "")
        if kind is not None and kind[1] == (p.multiple or p.nargs == -1):
            convert_as(p, kind[0])
    for sub in getattr(cmd, "commands", {}).values():
        convert_plain_values(sub)
    return cmd


def convert_flag(p: Parameter) -> bool:
    """Convert ``p`` as a bool if it is an on/off flag (typer's own ``--install-completion`` too:
    its default, None, would send it through pydantic on typer 0.29); whether it is one."""
    if not getattr(p, "is_bool_flag", False):
        return False
    convert_as(p, bool)
    return True


def convert_as(p: Parameter, item: type) -> None:
    """``p``'s values converted as ``item`` by :class:`PlainValue` from now on."""
    p.__class__ = _plain_class(type(p))
    p.plain_item = item  # type: ignore[attr-defined]


class PlainValue(Parameter):
    """Mixed in before a typer parameter's class: the value converted with click's rules.

    click's ``Parameter.process_value`` (convert, check a required value, run the callback), with
    the conversion of :func:`convert_item`.
    """

    plain_item: type

    def process_value(self, ctx: Context, value: Any) -> Any:
        if value is None:
            value = () if self.multiple or self.nargs == -1 else None
        elif self.multiple or self.nargs == -1:
            if isinstance(value, str):
                raise BadParameter("Value must be an iterable.", ctx=ctx, param=typing.cast(Any, self))
            value = tuple(convert_item(self.plain_item, v, self, ctx) for v in value)
        else:
            value = convert_item(self.plain_item, value, self, ctx)
        if self.required and self.value_is_missing(value):
            raise MissingParameter(ctx=ctx, param=typing.cast(Any, self))
        if self.callback is not None:
            value = self.callback(ctx, self, value)
        return value


_CLASSES: dict[type, type] = {}


def _plain_class(base: type) -> type:
    """``base`` with :class:`PlainValue` in front (one class per base)."""
    if issubclass(base, PlainValue):
        return base
    if base not in _CLASSES:
        _CLASSES[base] = type(f"Plain{base.__name__}", (PlainValue, base), {"__module__": __name__})
    return _CLASSES[base]


def convert_item(item: type, value: Any, param: Any = None, ctx: Context | None = None) -> Any:
    """One value as ``item``, as click's BOOL, STRING, INT, FLOAT and Path (default settings) convert it.
    ``param`` is typed ``Any``: typer 0.29.4 types its exceptions' ``param`` as its private parameter class."""
    if item is bool:
        return _bool(value, param, ctx)
    if item is str:
        return value if isinstance(value, str) else str(value)
    if item is Path:
        path = value if isinstance(value, Path) else Path(value)
        if path.exists() and not os.access(path, os.R_OK):
            raise BadParameter(f"Path {str(value)!r} is not readable.", ctx=ctx, param=param)
        return path
    try:
        return item(value)
    except ValueError:
        raise BadParameter(f"{value!r} is not a valid {item.__name__}.", ctx=ctx, param=param) from None


def _bool(value: Any, param: Any, ctx: Context | None) -> bool:
    """click's BOOL: a flag's True/False, or one of the words an environment variable may hold."""
    if value in (False, True):
        return bool(value)
    word = str(value).strip().lower()
    if word in ("1", "true", "t", "yes", "y", "on"):
        return True
    if word in ("0", "false", "f", "no", "n", "off"):
        return False
    raise BadParameter(f"{value!r} is not a valid boolean.", ctx=ctx, param=param)

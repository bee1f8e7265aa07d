"""Option values of the plain kinds converted without pydantic: a start-up cost, not a behaviour.

typer 0.2x converts every command-line value through a pydantic ``TypeAdapter`` built on first
use, and importing pydantic for it costs about 80-100 ms of every ``stlgan fmt``. stlgan's options
are nearly all of a few plain kinds, so :func:`install` gives each parameter of a command a
converter that handles them with typer's own pydantic-free helpers:

- ``str`` (a str stays itself), ``Path`` (through typer's ``coerce_cli_path``, which does the
  ``exists``/``readable`` ... checks), ``int`` and ``float`` without bounds (plain decimal text),
  ``Enum`` choices (typer's ``coerce_cli_choice``), and lists of these.

Anything else (bounded numbers, exponents, dates, ...), and any value it cannot convert or that
fails a check, goes to typer's own conversion, so the results and every error message are
typer's.
With a typer that has no such internals (older releases convert through click), nothing is
installed.
"""

from __future__ import annotations

import re
from enum import Enum
from pathlib import Path
from typing import Any, get_args, get_origin

_DECIMAL = re.compile(r"0|-?[1-9][0-9]{0,17}")  # what int() and pydantic read alike, below 2**63
_FIXED_POINT = re.compile(r"-?[0-9]{1,15}(\.[0-9]{1,15})?")  # what float() and pydantic read alike


class _Fallback(Exception):
    """This value is for typer's own conversion."""


class PlainCoercion:
    """A parameter's converter: the plain kinds here, everything else through typer (see module)."""

    def __init__(self, param: Any) -> None:
        self.param = param
        self.typer_coercion: Any = None

    def coerce(self, value: Any, param: Any, ctx: Any) -> Any:
        """``value`` converted as typer would (``param``, ``ctx``: as typer passes them)."""
        many = param.multiple or param.nargs == -1
        if value is None:
            return () if many else None
        try:
            if many and isinstance(value, str):
                raise _Fallback
            return self._convert(value, param, ctx)
        except Exception:  # noqa: BLE001 - typer converts again and reports in its own words
            return self._typer(param).coerce(value, param=param, ctx=ctx)

    def _typer(self, param: Any) -> Any:
        if self.typer_coercion is None:
            from typer._coercion import build_runtime_param

            self.typer_coercion = build_runtime_param(param.type_descriptor)
        return self.typer_coercion

    def _convert(self, value: Any, param: Any, ctx: Any) -> Any:
        annotation = param.type_descriptor.annotation
        if get_origin(annotation) is list:
            (item_type,) = get_args(annotation)
            items = value if isinstance(value, list | tuple) else [value]
            return [self._leaf(item_type, item, param, ctx) for item in items]
        return self._leaf(annotation, value, param, ctx)

    def _leaf(self, kind: Any, value: Any, param: Any, ctx: Any) -> Any:
        info = param.type_descriptor.parameter_info
        if info.parser is not None:
            raise _Fallback
        if isinstance(kind, type) and issubclass(kind, Enum):
            from typer._param_types import coerce_cli_choice

            return coerce_cli_choice(value, choices=tuple(kind), case_sensitive=info.case_sensitive, ctx=ctx)
        if kind is str and isinstance(value, str):
            return value
        if kind is int and info.min is None and info.max is None and not info.clamp:
            if isinstance(value, int) and not isinstance(value, bool):
                return value
            if isinstance(value, str) and _DECIMAL.fullmatch(value):
                return int(value)
        if kind is float and info.min is None and info.max is None and not info.clamp:
            if isinstance(value, int | float) and not isinstance(value, bool):
                return float(value)
            if isinstance(value, str) and _FIXED_POINT.fullmatch(value):
                return float(value)
        if isinstance(kind, type) and issubclass(kind, Path) and info.path_type is None:
            from typer._param_types import coerce_cli_path

            if isinstance(value, str) and value and "\0" not in value:
                value = kind(value)
            if isinstance(value, kind):
                return coerce_cli_path(value, info, path_type=kind, param=param, ctx=ctx)
        raise _Fallback


def install(params: list[Any]) -> None:
    """Give each typer parameter in ``params`` a :class:`PlainCoercion` (where typer has them)."""
    for param in params:
        if hasattr(param, "type_descriptor") and getattr(param, "_runtime_param", False) is None:
            param._runtime_param = PlainCoercion(param)

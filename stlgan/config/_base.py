"""The typed configuration layer's base: one model class, one loader, one error format.

Every stlgan setting is a field of a frozen pydantic model (:class:`ConfigModel`) that refuses
unknown keys, booleans where integers are expected, strings where numbers are expected, and
non-finite numbers. :func:`load_config` is the one way a YAML file, a mapping or a run's stored
config becomes such a model; every problem it finds is reported as one line of a
:class:`~stlgan.errors.ConfigError`, with the field's dotted path and what was expected::

    cfg.yaml: policy.steps: must be ≥ 1, got 0
    cfg.yaml: policy.lr: must be a finite number, got nan

Dotted overrides (``--set policy.steps=300`` on the command line) are applied to the mapping
before it is validated, so an override is checked exactly like a key of the file.
"""

from __future__ import annotations

import copy
import os
import re
import types
import typing
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError
from pydantic._internal._model_construction import ModelMetaclass

from stlgan.errors import ConfigError

#: A config file larger than this is refused before it is parsed (configs are a few hundred bytes).
MAX_CONFIG_BYTES = 1 << 20
#: Mappings and lists may nest this deep in a config (the deepest real one nests 3 levels).
MAX_CONFIG_DEPTH = 16
#: At most this many problems are listed; the rest are counted.
MAX_REPORTED_PROBLEMS = 20

Model = TypeVar("Model", bound="ConfigModel")
#: a number that YAML 1.1 leaves as text (``1e-3``: no decimal point)
_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+")
#: an override: ``"key.sub=value"`` (value parsed as YAML) or ``("key.sub", value)``
Override = str | tuple[str, Any]


class _ConfigMeta(ModelMetaclass):
    """Direct construction (``PolicyConfig(steps=0)``) raises :class:`ConfigError`, like the loader.

    A metaclass, not ``__init__``: pydantic calls a model's own ``__init__`` for nested sections
    too, which would stop validation at the first problem. ``_positional`` names the fields that
    may be given positionally (``BooleanLayerConfig(2, "and")``).
    """

    def __call__(cls, *args: Any, **data: Any) -> Any:
        names = getattr(cls, "_positional", ())
        if len(args) > len(names):
            raise TypeError(f"{cls.__name__} takes at most {len(names)} positional arguments")
        data.update(zip(names, args, strict=False))
        try:
            return super().__call__(**data)
        except ValidationError as exc:
            raise ConfigError(format_errors(exc, typing.cast("type[ConfigModel]", cls))) from None


class ConfigModel(BaseModel, metaclass=_ConfigMeta):
    """Base of every config: frozen, unknown keys refused, strict types, finite numbers.

    Strict means: an integer field takes only integers (not ``true``, not ``2.0``, not ``"2"``),
    a number field takes integers and floats (not booleans or strings), a choice field takes one
    of its ``Literal`` values. Constructing a model directly raises :class:`ConfigError` as
    :func:`load_config` does.
    """

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True, allow_inf_nan=False)

    def to_dict(self) -> dict[str, Any]:
        """A plain JSON/YAML-serialisable mapping of every field (inverse of :meth:`from_dict`)."""
        return self.model_dump(mode="json")

    @classmethod
    def from_dict(cls: type[Model], data: Mapping[str, Any] | None, where: str | None = None) -> Model:
        """Validate a mapping (None: all defaults); problems → :class:`ConfigError` naming ``where``."""
        return load_config(data, cls, where=where)

    def replace(self: Model, **changes: Any) -> Model:
        """A validated copy with some fields changed (the original is never mutated)."""
        return load_config({**self.to_dict(), **changes}, type(self))


def load_config(
    source: str | os.PathLike[str] | Mapping[str, Any] | None,
    model: type[Model],
    overrides: Iterable[Override] = (),
    *,
    where: str | None = None,
    defaults: Mapping[str, Any] | None = None,
    section: str | None = None,
) -> Model:
    """The one loader of configs: a YAML file, a mapping or None (all defaults) → ``model``.

    Args:
        source: a path to a YAML file (read with ``yaml.safe_load`` only), a mapping, or None.
        model: the :class:`ConfigModel` subclass to build.
        overrides: dotted ``key.sub=value`` settings applied over the source (see
            :func:`apply_overrides`); unknown keys are refused with the list of known ones.
        where: names the source in messages (default: the file's path, or nothing).
        defaults: keys filled in where the source leaves them out.
        section: a file holding only this one section (``policy:``) is read as that section.

    Raises:
        ConfigError: an unreadable, binary, oversized or too deeply nested file, invalid YAML, not
            a mapping, an unknown override key, or any invalid value (one line per problem).
    """
    if source is None:
        data: dict[str, Any] = {}
    elif isinstance(source, Mapping):
        data = copy.deepcopy(dict(source))
    else:
        where = where or str(source)
        data = read_yaml_mapping(source)
    prefix = f"{where}: " if where else ""
    if not isinstance(data, dict):
        raise ConfigError(f"{prefix}expected a mapping of settings, got {type(data).__name__}")
    _check_depth(data, prefix)
    if section is not None and set(data) == {section} and isinstance(data[section], dict):
        data = data[section]
    if defaults:
        data = {**defaults, **data}
    data = apply_overrides(data, model, overrides)
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_errors(exc, model, where)) from None
    except RecursionError:
        raise ConfigError(f"{prefix}nested too deeply") from None


def read_yaml_mapping(path: str | os.PathLike[str]) -> Any:
    """Read a YAML file safely: size-capped, UTF-8 text only, ``yaml.safe_load``; ``None`` → ``{}``."""
    source = Path(path)
    try:
        with source.open("rb") as handle:
            raw = handle.read(MAX_CONFIG_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{source}: cannot read config ({exc.strerror or exc})") from None
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError(f"{source}: larger than {MAX_CONFIG_BYTES // 1024} KiB; not a config file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{source}: not a text (UTF-8) file: byte {exc.start} cannot be decoded") from None
    if "\x00" in text:
        raise ConfigError(f"{source}: not a text file (it holds NUL bytes)")
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{source}: not valid YAML ({_short(str(exc).splitlines()[0], 120)})") from None
    except RecursionError:
        raise ConfigError(f"{source}: nested deeper than {MAX_CONFIG_DEPTH} levels") from None
    return {} if data is None else data


def _check_depth(data: Any, prefix: str) -> None:
    """Refuse mappings/lists nested deeper than :data:`MAX_CONFIG_DEPTH` (iteratively: no recursion)."""
    stack = [(data, 1)]
    while stack:
        value, depth = stack.pop()
        if depth > MAX_CONFIG_DEPTH:
            raise ConfigError(f"{prefix}nested deeper than {MAX_CONFIG_DEPTH} levels")
        if isinstance(value, dict):
            stack.extend((v, depth + 1) for v in value.values())
        elif isinstance(value, list | tuple):
            stack.extend((v, depth + 1) for v in value)


# --------------------------------------------------------------------------------------- overrides
def parse_override(text: str) -> tuple[str, Any]:
    """``"policy.steps=300"`` → ``("policy.steps", 300)``: the value is parsed as YAML.

    ``key=`` sets null; ``rules=["G[0,5] (x > 0)"]`` sets a list.
    """
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"--set {text!r}: expected KEY=VALUE, e.g. policy.steps=300")
    try:
        parsed = yaml.safe_load(value) if value.strip() else None
    except yaml.YAMLError as exc:
        raise ConfigError(f"--set {key}: the value is not valid YAML ({str(exc).splitlines()[0]})") from None
    if isinstance(parsed, str) and _NUMBER.fullmatch(parsed.strip()):
        parsed = float(parsed)  # YAML 1.1 reads 1e-3 as text; on a command line it means the number
    return key, parsed


def apply_overrides(
    data: dict[str, Any], model: type[ConfigModel], overrides: Iterable[Override]
) -> dict[str, Any]:
    """``data`` with each dotted override set (a copy); unknown keys → ConfigError listing the known.

    Each dot descends into a nested section (``policy.steps``, ``inference.epochs``); a section
    the data leaves out (or sets to null) is created.
    """
    result = copy.deepcopy(data)
    for override in overrides:
        key, value = parse_override(override) if isinstance(override, str) else override
        parts = key.split(".")
        current_model: type[ConfigModel] | None = model
        target = result
        for depth, part in enumerate(parts):
            where = ".".join(parts[:depth]) or "the config"
            if current_model is None:
                raise ConfigError(f"--set {key}: {where} is not a section with keys")
            if part not in current_model.model_fields:
                known = ", ".join(current_model.model_fields)
                raise ConfigError(f"--set {key}: unknown key {part!r} in {where}; known keys: {known}")
            if depth == len(parts) - 1:
                target[part] = value
                break
            current_model = _section_model(current_model.model_fields[part].annotation)
            child = target.get(part)
            if child is None:
                child = target[part] = {}
            if not isinstance(child, dict):
                raise ConfigError(f"--set {key}: {'.'.join(parts[: depth + 1])} is not a mapping")
            target = child
    return result


def _section_model(annotation: Any) -> type[ConfigModel] | None:
    """The ConfigModel a field holds (through ``X | None``), or None for a plain value."""
    if isinstance(annotation, type) and issubclass(annotation, ConfigModel):
        return annotation
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        for arg in typing.get_args(annotation):
            found = _section_model(arg)
            if found is not None:
                return found
    return None


# ------------------------------------------------------------------------------------------ errors
def format_errors(error: ValidationError, model: type[ConfigModel], where: str | None = None) -> str:
    """One line per problem: ``where: path.to.field: what was expected, got value``."""
    prefix = f"{where}: " if where else ""
    lines = []
    problems = error.errors()
    for problem in problems[:MAX_REPORTED_PROBLEMS]:
        loc = problem["loc"]
        path = _path(loc)
        lines.append(f"{prefix}{path + ': ' if path else ''}{_message(problem, model)}")
    if len(problems) > MAX_REPORTED_PROBLEMS:
        lines.append(f"{prefix}... and {len(problems) - MAX_REPORTED_PROBLEMS} more problems")
    return "\n".join(lines)


def _path(loc: Sequence[Any]) -> str:
    text = ""
    for part in loc:
        if isinstance(part, int):
            text += f"[{part}]"
        elif not isinstance(part, str) or "[" in part or part.startswith("function-"):
            continue  # pydantic's internal tags (union members, validators)
        else:
            text += f".{part}" if text else part
    return text


_EXPECTED = {
    "int_type": "must be an integer",
    "int_parsing": "must be an integer",
    "int_from_float": "must be an integer",
    "float_type": "must be a number",
    "float_parsing": "must be a number",
    "bool_type": "must be true or false",
    "bool_parsing": "must be true or false",
    "string_type": "must be a string",
    "finite_number": "must be a finite number",
    "model_type": "must be a mapping of settings",
    "model_attributes_type": "must be a mapping of settings",
    "dict_type": "must be a mapping",
    "tuple_type": "must be a list",
    "list_type": "must be a list",
}


def _message(problem: Any, model: type[ConfigModel]) -> str:
    kind, ctx = problem["type"], problem.get("ctx") or {}
    if kind == "extra_forbidden":
        known = _known_keys(model, problem["loc"][:-1])
        return "unknown key" + (f"; known keys: {', '.join(known)}" if known else "")
    if kind == "missing":
        return "is required"
    if kind == "value_error":
        return str(ctx.get("error", problem["msg"]))
    bounds = {
        "greater_than_equal": ("≥", "ge"),
        "greater_than": (">", "gt"),
        "less_than_equal": ("≤", "le"),
        "less_than": ("<", "lt"),
    }
    if kind in bounds:
        symbol, name = bounds[kind]
        bound = ctx.get(name)
        if isinstance(bound, float) and bound.is_integer():
            bound = int(bound)  # "must be > 0", not "> 0.0"
        text = f"must be {symbol} {bound}"
    elif kind == "literal_error":
        text = f"must be one of {ctx.get('expected')}"
    elif kind == "too_short":
        text = f"must have at least {ctx.get('min_length')} item(s)"
    elif kind == "too_long":
        text = f"must have at most {ctx.get('max_length')} item(s)"
    else:
        text = _EXPECTED.get(kind, problem["msg"])
    given = problem["input"]
    if kind == "float_type" and isinstance(given, str) and _NUMBER.fullmatch(given.strip()):
        text += f" (YAML reads {given} as text: write it with a decimal point, e.g. 1.0e-3)"
    return f"{text}, got {_short(repr(given))}"


def _known_keys(model: type[ConfigModel], loc: Sequence[Any]) -> list[str]:
    """The field names of the (nested) model at ``loc``."""
    current: type[ConfigModel] | None = model
    for part in loc:
        if current is None:
            return []
        if isinstance(part, int):
            continue
        field = current.model_fields.get(part)
        if field is None:
            return []
        current = _section_model(_item_annotation(field.annotation))
    return list(current.model_fields) if current is not None else []


def _item_annotation(annotation: Any) -> Any:
    """``tuple[X, ...]`` (also inside ``Annotated`` / ``| None``) → ``X``; anything else unchanged."""
    for arg in (annotation, *typing.get_args(annotation)):
        if typing.get_origin(arg) is typing.Annotated:
            arg = typing.get_args(arg)[0]
        if typing.get_origin(arg) in (tuple, list):
            return typing.get_args(arg)[0]
    return annotation


def _short(text: str, limit: int = 60) -> str:
    return text if len(text) <= limit else text[: limit - 1] + "…"


def as_tuple(value: Any) -> Any:
    """YAML gives lists; the frozen models hold tuples (so a config cannot be changed in place)."""
    return tuple(value) if isinstance(value, list) else value

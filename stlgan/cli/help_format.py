"""One style for every ``--help`` page, whatever typer version renders it.

Typer's own rendering changes between releases (0.29 writes ``{DEMOS}`` in the usage line and a
Python type such as ``<list[Path]>`` after each option). stlgan's pages follow the click and GNU
conventions instead, the same on every page:

- usage: ``stlgan plot [OPTIONS] DEMOS`` (arguments by their metavar, ``[NAME]`` when optional);
- an option: its short flag first (``-o, --output PATH``), then the metavar its declaration
  gives (``N``, ``PATH``, ``FORMULA``, a choice list ``ascii|unicode|...``), never a type name;
- defaults written one way, ``[default: X]`` at the end of the help text, and ``[required]`` for
  a required option.

``tests/cli/test_help.py`` walks every command's page and checks these rules.
"""

from __future__ import annotations

from enum import Enum
from typing import Any

import typer.core

from stlgan.cli._coercion import install as install_coercion

try:  # typer ≥ 0.24 vendors click
    from typer._click.utils import make_default_short_help
except ImportError:  # pragma: no cover - older typer, on click itself
    from click.utils import make_default_short_help  # type: ignore[no-redef]


def _default_text(param: Any) -> str | None:
    """``X`` of ``[default: X]``, or None where nothing is shown (flags, no default, hidden)."""
    if isinstance(param.show_default, str):  # a default described in words
        return param.show_default
    if getattr(param, "is_flag", False) or param.default is None or param.show_default is False:
        return None
    default = param.default
    if isinstance(default, Enum):
        return str(default.value)
    if isinstance(default, list | tuple):
        return ", ".join(str(v.value if isinstance(v, Enum) else v) for v in default) or None
    return str(default)


def _metavar(param: Any) -> str:
    return param.metavar or param.name.upper()


def option_record(param: Any) -> tuple[str, str]:
    """``("-o, --output PATH", "help  [default: X]")`` of one option."""
    names = sorted(param.opts, key=lambda name: (name.startswith("--"), name))
    label = ", ".join(names)
    if param.secondary_opts:
        label += " / " + ", ".join(param.secondary_opts)
    if not getattr(param, "is_flag", False) and param.nargs != 0:
        label += f" {_metavar(param)}"
    extras = []
    default = _default_text(param)
    if default is not None:
        extras.append(f"default: {default}")
    if param.required:
        extras.append("required")
    text = (param.help or "").strip()
    if extras:
        text = f"{text}  [{'; '.join(extras)}]" if text else f"[{'; '.join(extras)}]"
    return label, text


def argument_record(param: Any) -> tuple[str, str]:
    """``("DEMOS", "help")`` of one argument."""
    return _metavar(param), (param.help or "").strip()


def usage_pieces(command: Any, ctx: Any) -> list[str]:
    """``[OPTIONS] DEMOS [OUT] ...``: the arguments by their metavar, optional ones bracketed."""
    pieces = [command.options_metavar] if command.options_metavar else []
    for param in command.get_params(ctx):
        if param.param_type_name != "argument":
            continue
        piece = _metavar(param)
        if not param.required:
            piece = f"[{piece}]"
        if param.nargs == -1:
            piece += "..."
        pieces.append(piece)
    return pieces


def write_parameters(command: Any, ctx: Any, formatter: Any) -> None:
    """The ``Arguments:`` and ``Options:`` sections of ``command``'s help page."""
    arguments, options = [], []
    for param in command.get_params(ctx):
        if getattr(param, "hidden", False):
            continue
        if param.param_type_name == "argument":
            arguments.append(argument_record(param))
        else:
            options.append(option_record(param))
    if arguments:
        with formatter.section("Arguments"):
            formatter.write_dl(arguments)
    if options:
        with formatter.section("Options"):
            formatter.write_dl(options)


class StlganCommand(typer.core.TyperCommand):
    """A command whose help page follows :mod:`stlgan.cli.help_format`'s style.

    Its parameters convert their values without pydantic where they can
    (:mod:`stlgan.cli._coercion`).
    """

    def get_params(self, ctx: Any) -> list[Any]:
        params = super().get_params(ctx)  # with the help option click makes on each call
        install_coercion(params)
        return params

    def collect_usage_pieces(self, ctx: Any) -> list[str]:
        return usage_pieces(self, ctx)

    def format_options(self, ctx: Any, formatter: Any) -> None:
        write_parameters(self, ctx, formatter)


class StlganHelpGroup(typer.core.TyperGroup):
    """A group of commands (``stlgan sweep``) whose help page follows the same style."""

    def get_params(self, ctx: Any) -> list[Any]:
        params = super().get_params(ctx)  # typer adds options after __init__, click the help option
        install_coercion(params)
        return params

    def collect_usage_pieces(self, ctx: Any) -> list[str]:
        return [*([self.options_metavar] if self.options_metavar else []), self.subcommand_metavar]

    def format_options(self, ctx: Any, formatter: Any) -> None:
        write_parameters(self, ctx, formatter)
        self.format_commands(ctx, formatter)

    def command_summaries(self, ctx: Any) -> list[tuple[str, Any]]:
        """``(name, command or its help text)`` of every command the help page lists.

        A group that loads its commands lazily gives the text of those not loaded yet.
        """
        listed = [(name, self.get_command(ctx, name)) for name in self.list_commands(ctx)]
        return [(name, command) for name, command in listed if command is not None and not command.hidden]

    def format_commands(self, ctx: Any, formatter: Any) -> None:
        """The ``Commands:`` section, as click writes it: a name and a summary cut to the width."""
        rows = self.command_summaries(ctx)
        if not rows:
            return
        limit = formatter.width - 6 - max(len(name) for name, _ in rows)
        with formatter.section("Commands"):
            formatter.write_dl(
                [
                    (
                        name,
                        make_default_short_help(what, limit)
                        if isinstance(what, str)
                        else what.get_short_help_str(limit),
                    )
                    for name, what in rows
                ]
            )


class StlganGroup(StlganHelpGroup):
    """The ``stlgan`` group: the same help style, and ``--debug`` accepted after the subcommand.

    ``stlgan monitor f.stl d.npz --debug`` works as ``stlgan --debug monitor ...`` does: the
    group takes every ``--debug`` that follows the subcommand (up to a ``--``) out of its
    arguments before the subcommand parses them.
    """

    def parse_args(self, ctx: Any, args: list[str]) -> list[str]:
        import importlib

        args = list(args)
        end = args.index("--") if "--" in args else len(args)
        # stlgan.cli.app imports this module; the name `stlgan.cli.app` is the app object there
        importlib.import_module("stlgan.cli.app").set_debug("--debug" in args[:end])
        names = set(self.list_commands(ctx))
        first_command = next((i for i, arg in enumerate(args[:end]) if arg in names), end)
        kept = [arg for i, arg in enumerate(args) if not (first_command < i < end and arg == "--debug")]
        return super().parse_args(ctx, kept)

"""Every command's ``--help`` follows one style (stlgan.cli.help_format): the rules of issue 16.

- arguments by their metavar (``DEMOS``), never ``{demos}``; no Python type such as
  ``<list[Path]>`` or ``<int>`` anywhere on a page;
- every option that takes a value declares a meaningful metavar (``N``, ``PATH``, ``FORMULA``, or
  its choices ``ascii|unicode|...``), ``--style`` shows its choices;
- a short flag means one long option on every page (``-o`` is ``--output``), and a long option
  has the same short flag everywhere;
- defaults are written one way, ``[default: X]``, never "(default ...)" inside the help text.
"""

from __future__ import annotations

import re

import pytest
import typer.main

from stlgan.cli import app
from tests.cli.support import run_main

GROUP = typer.main.get_command(app)


def _walk(group, prefix: tuple[str, ...] = ()) -> dict[str, object]:
    """Every command by its words (``"sweep run"``), groups and their subcommands alike (the
    root group loads each command's module as it is asked for it)."""
    found = {}
    for name in group.list_commands(None):
        command = group.get_command(None, name)
        words = (*prefix, name)
        found[" ".join(words)] = command
        if hasattr(command, "commands"):
            found.update(_walk(command, words))
    return found


ALL = _walk(GROUP)
COMMANDS = sorted(ALL)
OPTION_METAVAR = re.compile(r"^[A-Z][A-Z0-9_]*(( |=)[A-Z][A-Z0-9_]*)*$|^[a-z]+(\|[a-z]+)+$")
ARGUMENT_METAVAR = re.compile(r"^[A-Z][A-Z0-9_]*(\|([A-Z][A-Z0-9_]*|-))*$")
PYTHON_TYPE = re.compile(r"<[a-zA-Z_][\w\[\], .|]*>")


def _params(name: str):
    return [p for p in ALL[name].params if not getattr(p, "hidden", False)]


def test_every_command_is_listed_and_has_a_help_text():
    assert len(COMMANDS) >= 14
    assert {"sweep", "sweep run", "sweep summarise"} <= set(COMMANDS)
    for name in COMMANDS:
        assert ALL[name].help, name


@pytest.mark.parametrize("name", COMMANDS)
def test_help_page_style(capsys, name):
    code, page, err = run_main(capsys, *name.split(), "--help")
    assert code == 0, err
    short_code, short_page, _ = run_main(capsys, *name.split(), "-h")
    assert short_code == 0 and short_page == page
    usage = page.splitlines()[0]
    assert usage.startswith(f"Usage: stlgan {name} [OPTIONS]")
    assert "{" not in usage and "}" not in usage, usage
    assert not PYTHON_TYPE.search(page), PYTHON_TYPE.search(page)
    assert page.count("[default") == sum(
        "[default" in (p.help or "") or _shows_default(p) for p in _params(name)
    )
    for param in _params(name):
        help_text = param.help or ""
        assert help_text and not help_text[0].islower(), (name, param.name, help_text)
        assert help_text.rstrip().endswith((".", ")")), (name, param.name, help_text)
        assert not re.search(r"\(default|default:|\[\d+\]", help_text, re.IGNORECASE), (name, help_text)
        if param.param_type_name == "argument":
            assert param.metavar and ARGUMENT_METAVAR.match(param.metavar), (name, param.name)
            assert param.metavar in usage
        elif not getattr(param, "is_flag", False):
            assert param.metavar and OPTION_METAVAR.match(param.metavar), (name, param.name, param.metavar)


def _shows_default(param) -> bool:
    from stlgan.cli.help_format import _default_text

    return param.param_type_name == "option" and _default_text(param) is not None


def test_flags_mean_the_same_on_every_page():
    long_to_short: dict[str, set[frozenset[str]]] = {}
    short_to_long: dict[str, set[frozenset[str]]] = {}
    for name in COMMANDS:
        for param in _params(name):
            if param.param_type_name != "option":
                continue
            shorts = frozenset(o for o in param.opts if not o.startswith("--"))
            longs = frozenset(o for o in param.opts if o.startswith("--"))
            for long in longs:
                long_to_short.setdefault(long, set()).add(shorts)
            for short in shorts:
                short_to_long.setdefault(short, set()).add(longs)
    assert {k: v for k, v in long_to_short.items() if len(v) > 1} == {}
    assert {k: v for k, v in short_to_long.items() if len(v) > 1} == {}
    assert long_to_short["--output"] == {frozenset({"-o"})}
    assert long_to_short["--config"] == {frozenset({"-c"})}


def test_style_shows_its_choices_everywhere(capsys):
    pages = [name for name in COMMANDS if any("--style" in p.opts for p in _params(name))]
    assert {"fmt", "edit", "extract-formula"} <= set(pages)
    for name in pages:
        _, page, _ = run_main(capsys, *name.split(), "--help")
        assert "-s, --style ascii|unicode|latex|rtamt|english" in page, name

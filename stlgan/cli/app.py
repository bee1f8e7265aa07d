"""The Typer application and the CLI's one error boundary.

Commands live in the sibling modules (``formula_cmds``, ``monitor_cmd``, ``nn_cmds``,
``env_cmds``, ``policy_cmds``, ``adversarial_cmd``, ``demo_cmd``, ``sweep_cmds``) and register
themselves on :data:`app`. A module is imported only when one of its commands runs (or its help
or completion is asked for): :data:`COMMANDS` names each command's module and summary, so
``stlgan --help`` lists every command without importing any. Commands stay thin: parse options →
one library call → render. Heavy imports (torch, tslearn, matplotlib) happen inside the command
functions, so ``fmt``/``edit``/``monitor`` start without torch (or pydantic: see
:mod:`stlgan.cli.help_format`).

One error route: commands raise, :func:`main` reports. Exit codes: 0 success, 1 a negative
verdict (:class:`~stlgan.errors.NegativeVerdict`: ``monitor``, ``fmt --check``, failed sweep
trials), 2 bad input or usage (every other :class:`~stlgan.errors.StlganError`, a
:class:`~stlgan.errors.UsageError` included, and click's own usage errors), 130 interrupted. A
traceback is shown only with ``--debug`` (before or after the command) or ``STLGAN_DEBUG=1``.
"""

from __future__ import annotations

import contextlib
import importlib
import inspect
import os
import sys
from typing import Annotated, Any

import typer
import typer.main

from stlgan.cli.help_format import StlganCommand, StlganGroup
from stlgan.errors import NegativeVerdict, StlganError

#: The environment variables stlgan reads (shown at the end of ``stlgan --help``).
ENVIRONMENT_HELP = (
    "Environment: STLGAN_DEBUG=1 shows full tracebacks, as --debug does. "
    "STLGAN_TORCH_THREADS=N lets torch use N threads [default: 1]."
)


class StlganTyper(typer.Typer):
    """A Typer app whose commands render their help in stlgan's one style (``help_format``).

    ``stlgan`` itself and its command groups (``stlgan sweep``) are made with it.
    """

    def command(self, *args: Any, cls: Any = None, **kwargs: Any) -> Any:
        return super().command(*args, cls=cls or StlganCommand, **kwargs)


#: Every command of ``stlgan``, in the order ``stlgan --help`` lists them: the module of
#: ``stlgan.cli`` that defines it, and its summary (the first paragraph of its help; a test
#: checks that they agree).
COMMANDS: dict[str, tuple[str, str]] = {
    "generate": (
        "env_cmds",
        "Generate demonstrations of a case-study system (reproducible; written atomically).",
    ),
    "envs": ("env_cmds", "List the registered systems: name, description, horizon and features."),
    "plot": (
        "env_cmds",
        "Draw demonstrations (and a policy's rollouts), or an adversarial run's per-iteration curves.",
    ),
    "fmt": ("formula_cmds", "Pretty-print a formula file, or check that it is in canonical form."),
    "edit": (
        "formula_cmds",
        "Edit a formula: add conjuncts, replace or remove subformulas, simplify, minimise against data.",
    ),
    "monitor": (
        "monitor_cmd",
        "Check a formula on every trajectory of a demonstrations file (exact robustness at t=0).",
    ),
    "infer": ("nn_cmds", "Infer an STL formula that separates the positive from the negative trajectories."),
    "extract-formula": ("nn_cmds", "Print (or write) the formula a trained inference model decodes to."),
    "train-policy": (
        "policy_cmds",
        "Train a policy that maximises the robustness of models and formulas (conjoined).",
    ),
    "adversarial": (
        "adversarial_cmd",
        "The generative adversarial loop: infer a formula, train a policy, repeat; "
        "best/ holds one iteration.",
    ),
    "finetune": (
        "policy_cmds",
        "Continue training a policy on the learned (or edited) formula in another system variant.",
    ),
    "evaluate": (
        "policy_cmds",
        "Roll a policy out on fresh episodes: success rate and robustness against a formula.",
    ),
    "train-bc": (
        "policy_cmds",
        "Behavioural cloning baseline: the same LSTM, supervised on the demonstrations' actions.",
    ),
    "demo": (
        "demo_cmd",
        "Navigation end to end: expert data → adversarial training → learned formula, success rates, figure.",
    ),
    "sweep": (
        "sweep_cmds",
        "Run one command over a grid of settings and seeds on Ray (needs `pip install 'stlgan[ray]'`).",
    ),
}


class LazyGroup(StlganGroup):
    """The ``stlgan`` group, whose commands' modules are imported when a command is first needed.

    ``get_command`` imports the command's module (which registers it on :data:`app`) and builds
    it as typer would have; the ``Commands:`` section of ``stlgan --help`` uses the summaries
    of :data:`COMMANDS` for the modules not loaded, so it reads exactly as with every module
    loaded.
    """

    def list_commands(self, ctx: Any) -> list[str]:
        return [*COMMANDS, *(name for name in super().list_commands(ctx) if name not in COMMANDS)]

    def get_command(self, ctx: Any, cmd_name: str) -> Any:
        if cmd_name not in self.commands and cmd_name in COMMANDS:
            importlib.import_module(f"stlgan.cli.{COMMANDS[cmd_name][0]}")
            loaded = _typer_command(cmd_name)
            if loaded is not None:
                self.commands[cmd_name] = loaded
        return self.commands.get(cmd_name)

    def command_summaries(self, ctx: Any) -> list[tuple[str, Any]]:
        return [
            (name, self.commands[name] if name in self.commands else COMMANDS[name][1])
            for name in self.list_commands(ctx)
            if name not in self.commands or not self.commands[name].hidden
        ]


def _typer_command(name: str) -> Any:
    """The click command (or group) typer builds for ``name`` registered on :data:`app`."""
    settings = {
        "pretty_exceptions_short": app.pretty_exceptions_short,
        "rich_markup_mode": app.rich_markup_mode,
        "suggest_commands": getattr(app, "suggest_commands", True),
    }
    for info in app.registered_commands:
        callback_name = info.callback.__name__ if info.callback is not None else ""
        if (info.name or typer.main.get_command_name(callback_name)) == name:
            return _call(typer.main.get_command_from_info, info, settings)
    for group in app.registered_groups:
        if group.name == name:
            return _call(typer.main.get_group_from_info, group, settings)
    return None


def _call(build: Any, info: Any, settings: dict[str, Any]) -> Any:
    """``build(info, **settings)`` with the settings this typer version's ``build`` accepts."""
    accepted = inspect.signature(build).parameters
    return build(info, **{key: value for key, value in settings.items() if key in accepted})


app = StlganTyper(
    name="stlgan",
    cls=LazyGroup,
    help="Interpretable imitation learning with Signal Temporal Logic.",
    epilog=ENVIRONMENT_HELP,
    no_args_is_help=True,
    add_completion=True,
    context_settings={"help_option_names": ["-h", "--help"]},
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)

_state = {"debug": False}

# Typer re-exports click's usage errors only through their subclasses; find the common base
# (click.ClickException, vendored or not) so one handler covers every usage error.
_CLICK_EXCEPTION: Any = next(cls for cls in typer.BadParameter.__mro__ if cls.__name__ == "ClickException")


def debug_enabled() -> bool:
    """``--debug`` (before or after the subcommand) or ``STLGAN_DEBUG`` set to anything but 0."""
    return _state["debug"] or os.environ.get("STLGAN_DEBUG", "") not in ("", "0")


def set_debug(enabled: bool) -> None:
    """Record whether this invocation asked for ``--debug`` (see :class:`StlganGroup`)."""
    _state["debug"] = enabled


def _print_version(value: bool) -> None:
    if value:
        import stlgan

        print(f"stlgan {stlgan.__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    debug: Annotated[
        bool,
        typer.Option(
            "--debug", help="Show full tracebacks for errors (also after the command; or STLGAN_DEBUG=1)."
        ),
    ] = False,
    version: Annotated[
        bool,
        typer.Option("--version", callback=_print_version, is_eager=True, help="Print the version and exit."),
    ] = False,
) -> None:
    """Interpretable imitation learning with Signal Temporal Logic."""
    if debug:
        set_debug(True)


def main(argv: list[str] | None = None) -> None:
    """Console entry point: run the app and map errors to one line and an exit code.

    Every command runs inside :func:`stlgan.input_guard.guard_inputs`, so no output is written over
    a file the command read. ``argv=None`` means stlgan owns the process (the console script):
    then a Ctrl-C that arrives after the command has finished, while Python and torch shut down,
    ends the process quietly with 130 instead of printing a traceback from their clean-up.
    """
    from stlgan.input_guard import guard_inputs

    _file_size_limit_is_an_error()
    try:
        with guard_inputs():
            result = app(args=argv, prog_name="stlgan", standalone_mode=False)
    except typer.Abort:
        print("interrupted", file=sys.stderr)
        _exit(130, owns_process=argv is None)
    except _CLICK_EXCEPTION as exc:  # usage errors: unknown option, missing argument ...
        exc.show()
        _exit(exc.exit_code, owns_process=argv is None)
    except NegativeVerdict as exc:  # the check ran and said no: exit 1, never a traceback
        if str(exc):
            print(f"error: {exc}", file=sys.stderr)
        _exit(exc.exit_code, owns_process=argv is None)
    except StlganError as exc:
        if debug_enabled():
            raise
        print(f"error: {exc}", file=sys.stderr)
        _exit(exc.exit_code, owns_process=argv is None)
    except KeyboardInterrupt:
        if debug_enabled():
            raise
        print("interrupted", file=sys.stderr)
        _exit(130, owns_process=argv is None)
    except BrokenPipeError:  # `stlgan fmt ... | head`
        sys.stderr.close()
        sys.exit(0)
    except OSError as exc:  # a file the OS refused (the atomic writer reports its own as above)
        if debug_enabled():
            raise
        print(f"error: {_os_error_text(exc)}", file=sys.stderr)
        _exit(2, owns_process=argv is None)
    if result == 130:  # typer turns Ctrl-C inside a command into a silent exit code 130
        print("interrupted", file=sys.stderr)
    _exit(result if isinstance(result, int) else 0, owns_process=argv is None)


def _os_error_text(exc: OSError) -> str:
    """``PATH: reason`` (both paths of a failed rename) for an OSError that reached the CLI."""
    reason = os.strerror(exc.errno) if exc.errno is not None else (exc.strerror or str(exc))
    names = [str(name) for name in (exc.filename, exc.filename2) if name is not None]
    return f"{' -> '.join(names)}: {reason}" if names else reason


def _file_size_limit_is_an_error() -> None:
    """Under ``ulimit -f``, make an oversized write fail with EFBIG instead of killing the process.

    The default action of SIGXFSZ ends the process at once and leaves the writer's temporary file
    behind; ignored, the write returns EFBIG and becomes one ``error:`` line.
    """
    import signal

    if hasattr(signal, "SIGXFSZ"):
        with contextlib.suppress(ValueError, OSError):  # ValueError: not the main thread
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)


def _exit(code: int, *, owns_process: bool) -> None:
    """``sys.exit(code)``; when stlgan owns the process, a later Ctrl-C ends it quietly with 130."""
    if owns_process:
        import signal

        with contextlib.suppress(ValueError, OSError):
            signal.signal(signal.SIGINT, _interrupted_during_shutdown)
    sys.exit(code)


def _interrupted_during_shutdown(signum: int, frame: Any) -> None:
    with contextlib.suppress(Exception):
        sys.stdout.flush()
    with contextlib.suppress(Exception):
        sys.stderr.flush()
    os._exit(130)

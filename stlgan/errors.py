"""The error hierarchy. The library raises these; only the CLI turns them into exit codes.

Every error's message is written for the person at the terminal: where the problem is, what was
found and what was expected. The CLI prints ``str(error)`` on stderr and exits with
:attr:`StlganError.exit_code` (2: bad input or usage; 1: a :class:`NegativeVerdict`).
"""

from __future__ import annotations


class StlganError(Exception):
    """Base of every error stlgan raises on purpose (bad input, bad files, bad configs)."""

    exit_code = 2


class StlSyntaxError(StlganError):
    """Text that is not a formula of the language.

    Attributes:
        line: 1-based line of the offending character.
        column: 1-based column of the offending character.
        excerpt: the source line with a caret under the column.
        expected: a human description of what would have been valid there.
    """

    def __init__(self, message: str, *, line: int, column: int, excerpt: str, expected: str = ""):
        self.message = message
        self.line = line
        self.column = column
        self.excerpt = excerpt
        self.expected = expected
        super().__init__(f"line {line}, column {column}: {message}\n{excerpt}")


class SchemaError(StlganError):
    """A demonstrations file (or array) that does not follow the documented schema."""


class SignalError(StlganError):
    """A formula names a signal that the data (or system) does not have."""


class EvaluationError(StlganError):
    """A formula cannot be evaluated on a signal (for example a window that starts past its end)."""


class EditError(StlganError):
    """An edit that cannot be applied (the subformula to replace or remove is not there)."""


class ConfigError(StlganError):
    """A configuration file or option with unknown keys or invalid values."""


class ArtifactError(StlganError):
    """A model, policy or run folder that is missing, corrupt, of another format or unsafe."""


class OutputError(StlganError, OSError):
    """The OS refused to write an output (no permission, a full disk, a name too long ...).

    Also an :class:`OSError` carrying ``errno``, ``strerror`` and ``filename``, so code that
    handles OS failures of a write (a run folder adding its resume hint) keeps handling it; its
    message is the one-line ``PATH: cannot write (REASON)``.
    """

    def __init__(self, message: str, *, errno: int | None, strerror: str, filename: str):
        OSError.__init__(self, errno, strerror, filename)
        self.message = message

    def __str__(self) -> str:
        return self.message


class UsageError(StlganError):
    """Options or arguments that do not fit together (``--in-place`` with ``-o``, no objective ...).

    Raised by the CLI's commands for what typer's own parsing cannot see; exit 2 like every
    bad input.
    """


class NegativeVerdict(StlganError):
    """A check that ran to the end and said no (``monitor``, ``fmt --check``, failed sweep trials).

    Not an error of the input: the CLI exits with 1, and prints ``error: MESSAGE`` only when the
    verdict has a message (``monitor`` has already printed its report). ``--debug`` shows no
    traceback for it.
    """

    exit_code = 1

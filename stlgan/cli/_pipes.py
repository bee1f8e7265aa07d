"""Standard output that a closed pipe cannot turn into a failure.

``stlgan monitor f.stl big.npz | head`` closes the pipe after ten lines. Writing more raises
``BrokenPipeError`` (and rich's console answers it with ``SystemExit(1)``, which is ``monitor``'s
"violated" verdict). A reader that stopped reading is not an error of the command: the rest of the
output is dropped, standard output is pointed at ``/dev/null`` so that the interpreter's final
flush cannot fail either, and the command ends with the exit code it would have had.
"""

from __future__ import annotations

import io
import os
import sys


def write_stdout(text: str) -> bool:
    """Write ``text`` to standard output and flush it.

    Returns:
        True when it was written, False when the reader had closed the pipe (the text and any
        later output are then discarded).
    """
    if sys.stdout is None:  # started with standard output closed (`>&-`): nowhere to write
        return False
    try:
        sys.stdout.write(text)
        sys.stdout.flush()
    except BrokenPipeError:
        _discard_stdout()
        return False
    return True


def _discard_stdout() -> None:
    """Point file descriptor 1 at /dev/null: later writes and the exit-time flush succeed silently."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
    except OSError:  # pragma: no cover - no /dev/null
        return
    try:
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, io.UnsupportedOperation):  # stdout is not a real file (tests)
        pass
    finally:
        os.close(devnull)

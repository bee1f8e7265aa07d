"""Progress on stderr: a rich bar on a terminal, a line per tenth of the work in pipes and files.

Both are called as ``update(done, total, text="")``; standard output stays for results.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator


def note(message: str) -> None:
    """One line on stderr (what a command says about its work, never its result)."""
    print(message, file=sys.stderr)


@contextlib.contextmanager
def progress_bar(description: str) -> Iterator[Callable[..., None]]:
    """The CLI's one progress bar: rich on a terminal's stderr, silent in pipes and files.

    Yields ``update(done, total, text="")``.
    """
    if not sys.stderr.isatty():
        yield lambda done, total, text="": None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("{task.fields[info]}"),
        console=Console(stderr=True),
        transient=True,
    ) as bar:
        task = bar.add_task(description, total=None, info="")

        def update(done: int, total: int, text: str = "") -> None:
            bar.update(task, completed=done, total=total, info=text)

        yield update


class _ProgressLines:
    """``update(done, total, text="")`` that prints one stderr line per block of the work.

    Off a terminal a progress bar is silent; a long command would print nothing for minutes.
    This prints ``description: done/total (p%), text, 12 s elapsed, about 48 s left`` each time
    ``done`` crosses the next of ``blocks`` equal parts of ``total``, and at the end. With no
    total yet it prints at most one line every ``quiet_s`` seconds.
    """

    def __init__(self, description: str, blocks: int = 10, quiet_s: float = 30.0) -> None:
        import time

        self.description, self.blocks, self.quiet_s = description, blocks, quiet_s
        self.started = self.last_line = time.monotonic()
        self.block = 0

    def __call__(self, done: int, total: int | None, text: str = "") -> None:
        import time

        now = time.monotonic()
        if total:
            block = min(self.blocks, done * self.blocks // total)
            if block <= self.block:
                return
            self.block = block
        elif now - self.last_line < self.quiet_s:
            return
        self.last_line = now
        elapsed = now - self.started
        parts = [f"{done}/{total} ({done / total:.0%})" if total else str(done)]
        if text:
            parts.append(text)
        parts.append(f"{elapsed:.0f} s elapsed")
        if total and 0 < done < total:
            parts.append(f"about {elapsed * (total - done) / done:.0f} s left")
        print(f"{self.description}: {', '.join(parts)}", file=sys.stderr, flush=True)


@contextlib.contextmanager
def progress_log(description: str) -> Iterator[Callable[..., None]]:
    """:func:`progress_bar` on a terminal; in pipes and files, a line per tenth of the work.

    For the commands whose only output for minutes is their progress (``infer``,
    ``train-policy``, ``finetune``, ``train-bc``, ``generate``). Yields
    ``update(done, total, text="")``.
    """
    if sys.stderr.isatty():
        with progress_bar(description) as update:
            yield update
        return
    yield _ProgressLines(description)

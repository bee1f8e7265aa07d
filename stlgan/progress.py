"""One progress protocol for long work: ``progress(event)`` with a frozen :class:`ProgressEvent`.

The adversarial loop, its learned-dynamics callbacks and the CLI speak this protocol. The
trainers underneath (TLINet, the policy, behavioural cloning, PPO, the experts) report with the
older positional shape ``callback(done, total[, metrics])``; :func:`stage_reporter` turns such a
callback into events of one named stage, so every trainer's progress reaches a caller as events.

No torch and no stlgan imports here: any layer can report progress.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol


@dataclass(frozen=True)
class ProgressEvent:
    """One step of long work.

    Attributes:
        phase: what is running: the loop's ``"negatives"``, ``"inference"``, ``"policy"``,
            ``"score"``, ``"done"`` (an iteration finished), or the learned-dynamics ``"dynamics"``
            (a fit) and ``"selection"`` (choosing ``best/`` in the simulator).
        done: units of the phase finished so far (epochs, steps ...).
        total: units of the phase in all (``done == total``: the phase is over).
        iteration: the loop iteration, 0-based as in ``iter_000/`` and ``metrics.jsonl``; None
            outside the loop.
        iterations: the loop's total number of iterations; None outside the loop.
        metrics: the numbers the running trainer last reported (``loss``, ``robustness`` ...).
        record: with ``phase == "done"``, the finished iteration's metrics
            (:class:`stlgan.runs.IterationMetrics`).
    """

    phase: str
    done: int = 0
    total: int = 1
    iteration: int | None = None
    iterations: int | None = None
    metrics: Mapping[str, float] = field(default_factory=dict)
    record: Any = None


class Progress(Protocol):
    """Anything called with each :class:`ProgressEvent` (a progress bar, a logger, a test hook)."""

    def __call__(self, event: ProgressEvent) -> None: ...


def stage_reporter(
    progress: Progress | None, phase: str, *, iteration: int | None = None, iterations: int | None = None
) -> Callable[..., None] | None:
    """A trainer's ``callback(done, total[, metrics])`` that reports ``phase`` events to ``progress``.

    Only the numeric entries of the trainer's metrics are kept (they are what a bar can show).
    Returns None when ``progress`` is None, so a trainer does no reporting work at all.
    """
    if progress is None:
        return None

    def callback(done: int, total: int, metrics: Mapping[str, Any] | None = None, *_: Any) -> None:
        numbers = {
            k: v
            for k, v in (metrics or {}).items()
            if isinstance(v, (int, float)) and not isinstance(v, bool)
        }
        progress(
            ProgressEvent(
                phase, int(done), int(total), iteration=iteration, iterations=iterations, metrics=numbers
            )
        )

    return callback

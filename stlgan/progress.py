"""One progress protocol for long work: ``progress(event)`` with a frozen :class:`ProgressEvent`.

Every long-running function of the library takes ``progress: Progress | None`` and calls it with
events: the trainers (TLINet, the policy, behavioural cloning, PPO and GAIL), the experts that
generate demonstrations, the adversarial loop and its learned-dynamics callbacks. A trainer
reports its own phase (``"inference"``, ``"policy"`` ...); a caller that runs it as one stage of
larger work passes it :func:`within`, which adds the caller's context (the loop's iteration) to
every event.

No torch and no stlgan imports here: any layer can report progress.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

__all__ = ["Progress", "ProgressEvent", "report", "within"]


@dataclass(frozen=True)
class ProgressEvent:
    """One step of long work.

    Attributes:
        phase: what is running. Trainers: ``"inference"`` (TLINet epochs), ``"policy"`` (policy
            steps), ``"bc"`` (behavioural-cloning epochs), ``"ppo"`` (PPO timesteps), ``"gail"``
            (GAIL timesteps); ``"expert"`` (demonstrations generated) and ``"episodes"``
            (episodes recorded in a simulator). The adversarial loop adds ``"negatives"``,
            ``"score"``, ``"done"`` (an iteration finished), and with learned dynamics
            ``"dynamics"`` (a fit) and ``"selection"`` (choosing ``best/`` in the simulator).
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


def report(
    progress: Progress | None, phase: str, done: int, total: int, metrics: Mapping[str, float] | None = None
) -> None:
    """Send ``ProgressEvent(phase, done, total, metrics=...)`` to ``progress`` (nothing when None)."""
    if progress is not None:
        progress(ProgressEvent(phase, int(done), int(total), metrics=dict(metrics or {})))


def within(progress: Progress | None, **context: Any) -> Progress | None:
    """``progress`` for a stage of larger work: each event gets the fields in ``context``.

    ``within(progress, iteration=k, iterations=n)`` tags a trainer's events with the loop's
    iteration. Returns None when ``progress`` is None, so the stage does no reporting work at all.

    Raises:
        TypeError: a key of ``context`` is not a :class:`ProgressEvent` field.
    """
    if progress is None:
        return None
    names = {f.name for f in dataclasses.fields(ProgressEvent)}
    unknown = sorted(set(context) - names)
    if unknown:
        raise TypeError(f"not ProgressEvent fields: {', '.join(unknown)}")

    def forward(event: ProgressEvent) -> None:
        progress(dataclasses.replace(event, **context))

    return forward

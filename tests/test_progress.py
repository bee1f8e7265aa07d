"""The one progress protocol (stlgan.progress): events, report, within, and who sends them."""

from __future__ import annotations

import dataclasses

import pytest

from stlgan.envs import get_system
from stlgan.envs.generate import generate_demonstrations
from stlgan.progress import ProgressEvent, report, within


def test_report_sends_one_frozen_event_and_nothing_without_a_receiver() -> None:
    seen: list[ProgressEvent] = []
    metrics = {"loss": 0.5}
    report(seen.append, "policy", 3, 10, metrics)
    report(None, "policy", 4, 10)  # no receiver: no work, no error
    assert seen == [ProgressEvent("policy", 3, 10, metrics={"loss": 0.5})]
    metrics["loss"] = 9.0  # the event holds a copy, not the trainer's live dict
    assert seen[0].metrics == {"loss": 0.5}
    with pytest.raises(dataclasses.FrozenInstanceError):
        seen[0].done = 4  # type: ignore[misc]


def test_within_tags_every_event_of_a_stage_with_the_callers_context() -> None:
    seen: list[ProgressEvent] = []
    stage = within(seen.append, iteration=2, iterations=5)
    assert stage is not None
    report(stage, "inference", 1, 4, {"loss": 1.0})
    stage(ProgressEvent("policy", 7, 8))
    assert [(e.phase, e.done, e.total, e.iteration, e.iterations) for e in seen] == [
        ("inference", 1, 4, 2, 5),
        ("policy", 7, 8, 2, 5),
    ]
    assert seen[0].metrics == {"loss": 1.0}
    renamed: list[ProgressEvent] = []
    report(within(renamed.append, phase="expert"), "episodes", 1, 2)
    assert renamed[0].phase == "expert"


def test_within_of_no_receiver_is_none_and_unknown_fields_are_refused() -> None:
    assert within(None, iteration=1) is None
    with pytest.raises(TypeError, match="not ProgressEvent fields: round"):
        within(lambda event: None, round=1)


def test_generating_demonstrations_reports_expert_events() -> None:
    seen: list[ProgressEvent] = []
    generate_demonstrations(get_system("driving"), 4, seed=0, progress=seen.append)
    assert seen and {e.phase for e in seen} == {"expert"}
    assert (seen[-1].done, seen[-1].total) == (4, 4)

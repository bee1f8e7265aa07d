"""What the files of a run folder hold, read back field by field; and the folder's lock.

A run folder's JSON files may have been edited, truncated or replaced by anything at all; what
:mod:`stlgan.runs` reads back goes through here, so a hostile file is refused with one
:class:`~stlgan.errors.ArtifactError` naming the file and the field (``run.json: field 'seed':
expected an integer ≥ 0, got null``), never with a traceback. :class:`IterationMetrics` is the
schema of a ``metrics.jsonl`` line.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stlgan.errors import ArtifactError, StlganError
from stlgan.formula.parser import parse
from stlgan.formula.size import formula_size

try:  # POSIX; elsewhere run folders are not locked
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

#: the file a run folder's lock is taken on (``flock``)
LOCK_FILE_NAME = ".lock"


@dataclass(frozen=True)
class IterationMetrics:
    """One complete iteration of the adversarial loop: a line of ``metrics.jsonl``.

    Attributes:
        iteration: 0-based, as in ``iter_000/``.
        formula: the iteration's whole formula (learned ∧ frozen rules), canonical ASCII.
        learned: the network's own formula, without the frozen rules.
        train_mcr, val_mcr: TLINet's misclassification rate on its training sample and held-out
            share (None when the trainer reports none).
        margin: TLINet's robustness margin ε.
        negatives: negatives TLINet was trained against; ``pool``: negatives available.
        counterexamples: with ``accumulate_formulas``, pool negatives the frozen part still
            accepts (None in iteration 0 or without accumulation).
        policy_robustness, policy_satisfaction: the policy on its own objective.
        dtw_score: ``−Σ_i DTW(x^{i,π}, x^i)`` over the expert's starts (higher: closer; 0: equal).
        seconds: wall-clock time of the iteration.
        (written, not stored) size: the formula's :class:`~stlgan.formula.size.FormulaSize`.
        success_rate, true_robustness_mean, situations: against the system's true formula, when
            it has one (``situations``: success rate per situation).
        accumulated: with ``minimize_formula``, the learned conjuncts kept after the
            minimisation, without the config's rules (canonical ASCII): the part the next
            iteration freezes. None for lines written without minimisation.
        minimization: with ``minimize_formula``, what it did: ``size_before`` / ``size_after``
            (the formula's sizes before and after, rules included), ``removed``, ``over_budget``
            and ``tightened`` (counts), ``mcr_before`` / ``mcr_after`` (on the positives and the
            pool), ``positives`` and ``negatives`` (the traces it was measured on).
    """

    iteration: int
    formula: str
    learned: str
    train_mcr: float | None
    val_mcr: float | None
    margin: float | None
    negatives: int
    pool: int
    counterexamples: int | None
    policy_robustness: float
    policy_satisfaction: float
    dtw_score: float
    seconds: float
    success_rate: float | None = None
    true_robustness_mean: float | None = None
    situations: Mapping[str, float] | None = field(default=None)
    accumulated: str | None = None
    minimization: Mapping[str, Any] | None = field(default=None)

    #: keys written only when present (a true formula; the minimisation)
    OPTIONAL = ("success_rate", "true_robustness_mean", "situations", "accumulated", "minimization")

    def to_json(self) -> dict[str, Any]:
        """The metrics line as a dict (the optional keys only when present)."""
        data: dict[str, Any] = {
            "iteration": self.iteration,
            "formula": self.formula,
            "learned": self.learned,
            "train_mcr": self.train_mcr,
            "val_mcr": self.val_mcr,
            "margin": self.margin,
            "negatives": self.negatives,
            "pool": self.pool,
            "counterexamples": self.counterexamples,
            "policy_robustness": self.policy_robustness,
            "policy_satisfaction": self.policy_satisfaction,
            "dtw_score": self.dtw_score,
            "seconds": self.seconds,
        }
        for name in self.OPTIONAL:
            value = getattr(self, name)
            if value is not None:
                data[name] = dict(value) if name in ("situations", "minimization") else value
        data["size"] = _formula_size(self.formula)
        return data

    @classmethod
    def from_json(cls, data: Any, where: str) -> IterationMetrics:
        """Read a metrics line back, checking every field.

        Raises:
            ArtifactError: ``where: field 'name': expected ..., got ...`` for a missing or
                mistyped field.
        """
        if not isinstance(data, dict):
            raise ArtifactError(f"{where}: expected a JSON object, got {_describe(data)}")
        check = _FieldChecker(data, where)
        situations = check.optional("situations", dict, "a mapping of situation names to rates")
        if situations is not None and not all(
            isinstance(k, str) and _is_number(v) for k, v in situations.items()
        ):
            raise ArtifactError(f"{where}: field 'situations': expected numbers by situation name")
        return cls(
            iteration=check.integer("iteration"),
            formula=check.text("formula"),
            learned=check.text("learned"),
            train_mcr=check.number("train_mcr", optional=True),
            val_mcr=check.number("val_mcr", optional=True),
            margin=check.number("margin", optional=True),
            negatives=check.integer("negatives"),
            pool=check.integer("pool"),
            counterexamples=check.integer("counterexamples", optional=True),
            policy_robustness=check.number("policy_robustness"),
            policy_satisfaction=check.number("policy_satisfaction"),
            dtw_score=check.number("dtw_score"),
            seconds=check.number("seconds"),
            success_rate=check.number("success_rate", optional=True),
            true_robustness_mean=check.number("true_robustness_mean", optional=True),
            situations=situations,
            accumulated=check.text("accumulated", optional=True),
            minimization=check.optional("minimization", dict, "a mapping of minimisation figures"),
        )


def _formula_size(text: str) -> dict[str, int] | None:
    """The size of a metrics line's formula (derived on writing; readers ignore it)."""
    try:
        return formula_size(parse(text)).as_dict()
    except StlganError:
        return None


def with_article(word: str) -> str:
    """``word`` with its indefinite article (an adversarial run, a finetune run)."""
    return f"an {word}" if word[:1] in "aeiou" else f"a {word}"


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _describe(value: Any) -> str:
    """A short description of a found value for an error message (never the whole of it)."""
    if value is None:
        return "null"
    if isinstance(value, (dict, list)):
        return f"a JSON {'object' if isinstance(value, dict) else 'array'}"
    text = repr(value[:41] if isinstance(value, str) else value)
    return text if len(text) <= 40 else f"a {type(value).__name__} ({text[:30]}...)"


class _FieldChecker:
    """Typed access to a JSON object's fields, raising ``where: field 'name': expected ...``."""

    def __init__(self, data: dict[str, Any], where: str) -> None:
        self.data, self.where = data, where

    def _fail(self, name: str, expected: str) -> ArtifactError:
        found = "missing" if name not in self.data else f"got {_describe(self.data[name])}"
        return ArtifactError(f"{self.where}: field '{name}': expected {expected}, {found}")

    def _get(self, name: str, optional: bool, ok: Any, expected: str) -> Any:
        value = self.data.get(name)
        if value is None and optional:
            return None
        if value is None or not ok(value):
            raise self._fail(name, expected + (" or null" if optional else ""))
        return value

    def integer(self, name: str, optional: bool = False, minimum: int = 0) -> Any:
        def ok(v: Any) -> bool:
            return isinstance(v, int) and not isinstance(v, bool) and v >= minimum

        return self._get(name, optional, ok, f"an integer ≥ {minimum}")

    def number(self, name: str, optional: bool = False) -> Any:
        return self._get(name, optional, lambda v: _is_number(v) and math.isfinite(v), "a finite number")

    def text(self, name: str, optional: bool = False) -> Any:
        return self._get(name, optional, lambda v: isinstance(v, str), "a string")

    def optional(self, name: str, kind: type, expected: str) -> Any:
        return self._get(name, True, lambda v: isinstance(v, kind), expected)

    def mapping(self, name: str, optional: bool = False) -> Any:
        return self._get(name, optional, lambda v: isinstance(v, dict), "a JSON object")


def _read_json_text(source: Path, what: str) -> Any:
    """``json.loads`` of a file, with every way a hostile file can fail as one ArtifactError."""
    try:
        text = source.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ArtifactError(f"{source}: damaged {what} (not UTF-8 text at byte {exc.start})") from None
    except OSError as exc:
        raise ArtifactError(f"{source}: cannot read the {what} ({exc.strerror or exc})") from None
    try:
        return json.loads(text)
    except RecursionError:
        raise ArtifactError(f"{source}: damaged {what} (JSON nested too deeply)") from None
    except ValueError as exc:  # JSONDecodeError, and integers past Python's digit limit
        raise ArtifactError(f"{source}: damaged {what} ({str(exc)[:120]})") from None


def check_run_info(info: dict[str, Any], source: str, kind: str) -> None:
    """Check the fields of ``run.json`` every run has, and an adversarial run's ``config`` and ``data``.

    Raises:
        ArtifactError: naming ``source`` and the field: a run of another kind, or a field that is
            missing or of the wrong type (seed null or a string, data a list ...).
    """
    check = _FieldChecker(info, source)
    found = check.text("kind")
    if found != kind:
        folder = Path(source).parent
        raise ArtifactError(f"{folder}: {with_article(found)} folder, not {with_article(kind)} run")
    check.text("env")
    check.integer("seed")
    check.text("created", optional=True)
    if kind == "adversarial":
        check.mapping("config")
        data = check.mapping("data", optional=True)
        if data is not None:
            inner = _FieldChecker(data, f"{source}: field 'data'")
            inner.text("path", optional=True)
            inner.text("sha256", optional=True)
            inner.integer("positives", optional=True)


# ------------------------------------------------------------------------------------ the lock
def acquire_lock(folder: Path) -> int | None:
    """Take the folder's exclusive lock; returns the lock file's descriptor (None without fcntl).

    The lock is an ``flock`` on ``folder/.lock``, so the kernel releases it when the process
    exits, however it exits (SIGKILL included). The file holds the owner's process id, for the
    message the next process prints.

    Raises:
        ArtifactError: another process holds it ("RUN is in use by process N").
    """
    if fcntl is None:  # pragma: no cover - no flock on this platform
        return None
    lock_path = folder / LOCK_FILE_NAME
    try:
        fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise ArtifactError(f"{folder}: cannot lock the run folder ({exc.strerror or exc})") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        # The holder writes its process id just after it takes the lock: give it a moment.
        holder = ""
        for _ in range(50):
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
            if holder.isdigit():
                break
            time.sleep(0.01)
        os.close(fd)
        who = f"process {holder}" if holder.isdigit() else "another process"
        raise ArtifactError(
            f"{folder} is in use by {who} (one process at a time works on a run folder; "
            "wait for it to finish or stop it)"
        ) from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    return fd

"""The table a paper shows: mean ± std over seeds of each setting's final metrics, and curves."""

from __future__ import annotations

import fnmatch
import json
import math
import os
import statistics
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stlgan.errors import StlganError
from stlgan.formula.parser import parse
from stlgan.formula.size import formula_size
from stlgan.runs import read_metrics
from stlgan.sweep.spec import SweepError, first_line, setting_label

# --------------------------------------------------------------------------------------------
# Summary


#: Metrics shown first, in this order, when present; any other numeric final metric follows.
PREFERRED_METRICS = (
    "success_rate",
    "ood.success_rate",
    "conjuncts",
    "predicates",
    "val_mcr",
    "train_mcr",
    "reward",
    "dtw_score",
    "seconds",
)


@dataclass(frozen=True)
class SettingSummary:
    """Mean ± std over the seeds of one setting, per final metric."""

    setting: dict[str, Any]
    label: str
    seeds: tuple[int, ...]
    failed: int
    metrics: dict[str, tuple[float, float, int]]  # name → (mean, std, n)


def summarise(sweep_dir: str | os.PathLike[str]) -> list[SettingSummary]:
    """Group a sweep folder's finished trials by setting; mean ± std (sample std) of each metric.

    Final metrics of a trial: the numbers of its command's ``--json`` result (for
    ``adversarial``, those of the ``best`` iteration), the size of its formula (``conjuncts``,
    ``predicates``), its wall time (``seconds``), and the numbers of each follow-up command,
    prefixed with the follow-up's name (``ood.success_rate``).

    Raises:
        SweepError: not a sweep folder, or a damaged trial record.
    """
    groups: dict[str, dict[str, Any]] = {}
    for record in _records(Path(sweep_dir)):
        setting = record["setting"]
        label = setting_label(list(setting.items()))
        group = groups.setdefault(label, {"setting": setting, "seeds": [], "failed": 0, "values": {}})
        if record.get("status") != "ok":
            group["failed"] += 1
            continue
        group["seeds"].append(record.get("seed"))
        for name, value in final_metrics(record).items():
            group["values"].setdefault(name, []).append(value)
    summaries = []
    for label, group in groups.items():
        metrics = {name: _mean_std(values) for name, values in group["values"].items()}
        ordered = {k: metrics[k] for k in PREFERRED_METRICS if k in metrics}
        ordered.update({k: v for k, v in sorted(metrics.items()) if k not in ordered})
        summaries.append(
            SettingSummary(group["setting"], label, tuple(group["seeds"]), group["failed"], ordered)
        )
    return summaries


@dataclass(frozen=True)
class TrialMetrics:
    """One finished trial's final metrics (see :func:`final_metrics`)."""

    id: str
    label: str
    seed: int
    metrics: dict[str, float]


def trial_metrics(sweep_dir: str | os.PathLike[str]) -> list[TrialMetrics]:
    """The final metrics of each finished trial, in trial-name order.

    Raises:
        SweepError: not a sweep folder, or a damaged trial record.
    """
    return [
        TrialMetrics(
            str(record.get("id", "")),
            setting_label(list(record["setting"].items())),
            int(record.get("seed", -1)),
            final_metrics(record),
        )
        for record in _records(Path(sweep_dir))
        if record.get("status") == "ok"
    ]


def per_seed_table(rows: Sequence[TrialMetrics], metrics: Sequence[str] = ()) -> str:
    """One markdown row per trial (setting, seed, each metric's value): where a bar must hold
    on every seed, this is the table to read (``metrics`` as in :func:`markdown_table`)."""
    as_summaries = [
        SettingSummary({}, row.label, (row.seed,), 0, {k: (v, 0.0, 1) for k, v in row.metrics.items()})
        for row in rows
    ]
    names = select_metrics(as_summaries, metrics)
    lines = ["| setting | seed | " + " | ".join(names) + " |", "|" + "---|" * (len(names) + 2)]
    for row in rows:
        cells = [_short(row.metrics[name]) if name in row.metrics else "" for name in names]
        lines.append(f"| {row.label} | {row.seed} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _records(root: Path) -> list[dict[str, Any]]:
    if not (root / "sweep.json").is_file():
        raise SweepError(
            f"{root}: not a sweep folder (no sweep.json; run `stlgan sweep FILE -o {root}` first)"
        )
    records = []
    for path in sorted((root / "trials").glob("*.json")):
        try:
            record = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError, RecursionError) as exc:
            raise SweepError(f"{path}: damaged trial record ({first_line(exc)})") from None
        if not isinstance(record, dict) or not isinstance(record.get("setting"), dict):
            raise SweepError(f"{path}: damaged trial record (no setting)")
        records.append(record)
    return records


def final_metrics(record: Mapping[str, Any]) -> dict[str, float]:
    """The numeric final metrics of one finished trial record (see :func:`summarise`)."""
    result = record.get("result") or {}
    final = result.get("best") if isinstance(result.get("best"), dict) else result
    metrics = _numbers(final)
    formula = final.get("formula") if isinstance(final, dict) else None
    if isinstance(formula, str):
        metrics.update(_formula_measures(formula))
    if isinstance(record.get("seconds"), int | float):
        metrics["seconds"] = float(record["seconds"])
    for name, output in (record.get("after") or {}).items():
        metrics.update({f"{name}.{key}": value for key, value in _numbers(output).items()})
    return metrics


def _numbers(values: Any, prefix: str = "") -> dict[str, float]:
    """The finite numbers of a JSON object, nested objects' under dotted names
    (``situations.pedestrian.success_rate``); lists and strings are left out."""
    if not isinstance(values, dict):
        return {}
    skip = {"iteration", "seed", "iterations", "best_iteration"}
    numbers: dict[str, float] = {}
    for key, value in values.items():
        if key in skip:
            continue
        if isinstance(value, dict):
            numbers.update(_numbers(value, f"{prefix}{key}."))
        elif isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(float(value)):
            numbers[f"{prefix}{key}"] = float(value)
    return numbers


def _formula_measures(text: str) -> dict[str, float]:
    try:
        size = formula_size(parse(text))
    except StlganError:
        return {}
    return {"conjuncts": float(size.conjuncts), "predicates": float(size.predicates)}


def _mean_std(values: Sequence[float]) -> tuple[float, float, int]:
    mean = statistics.fmean(values)
    std = statistics.stdev(values) if len(values) > 1 else 0.0
    return mean, std, len(values)


def select_metrics(summaries: Sequence[SettingSummary], patterns: Sequence[str] = ()) -> list[str]:
    """The metric names of ``summaries`` (in their order), or those matching ``patterns``.

    A pattern is a name or a shell-style wildcard (``limit4_*.success_rate``); names come in the
    order of the patterns, each pattern's matches in the summaries' order.

    Raises:
        SweepError: a pattern that matches no metric (the message lists the metrics).
    """
    names: list[str] = []
    for summary in summaries:
        names += [name for name in summary.metrics if name not in names]
    if not patterns:
        return names
    chosen: list[str] = []
    for pattern in patterns:
        matches = [name for name in names if fnmatch.fnmatchcase(name, pattern)]
        if not matches:
            raise SweepError(f"--metric {pattern}: matches no metric; the metrics are {', '.join(names)}")
        chosen += [name for name in matches if name not in chosen]
    return chosen


def markdown_table(summaries: Sequence[SettingSummary], metrics: Sequence[str] = ()) -> str:
    """The summary as a markdown table: one row per setting, ``mean ± std`` per metric
    (``metrics``: names or wildcards, see :func:`select_metrics`; default every metric)."""
    names = select_metrics(summaries, metrics)
    header = ["setting", "seeds", *names]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for summary in summaries:
        seeds = f"{len(summary.seeds)}" + (f" ({summary.failed} failed)" if summary.failed else "")
        cells = [summary.label, seeds]
        for name in names:
            if name in summary.metrics:
                mean, std, _ = summary.metrics[name]
                cells.append(f"{_short(mean)} ± {_short(std)}")
            else:
                cells.append("")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def summary_json(summaries: Sequence[SettingSummary], metrics: Sequence[str] = ()) -> list[dict[str, Any]]:
    """The summary as JSON-ready objects (``metrics`` as in :func:`markdown_table`)."""
    names = set(select_metrics(summaries, metrics))
    return [
        {
            "setting": s.setting,
            "label": s.label,
            "seeds": list(s.seeds),
            "failed": s.failed,
            "metrics": {k: {"mean": m, "std": d, "n": n} for k, (m, d, n) in s.metrics.items() if k in names},
        }
        for s in summaries
    ]


def iteration_curves(sweep_dir: str | os.PathLike[str]) -> dict[str, dict[str, list[list[float]]]]:
    """Per setting label, per metric, one list of per-iteration values per seed (adversarial runs).

    Metrics: ``success_rate``, ``val_mcr``, ``dtw_score`` and ``conjuncts`` of each iteration's
    formula, read from each trial's ``metrics.jsonl``.
    """
    root = Path(sweep_dir)
    curves: dict[str, dict[str, list[list[float]]]] = {}
    for path in sorted((root / "trials").glob("*.json")):
        record = json.loads(path.read_text(encoding="utf-8"))
        run_dir = root / str(record.get("id", ""))
        if record.get("status") != "ok" or not (run_dir / "metrics.jsonl").is_file():
            continue
        rows = read_metrics(run_dir)
        label = setting_label(list(record["setting"].items()))
        series = curves.setdefault(label, {})
        for name in ("success_rate", "val_mcr", "dtw_score"):
            series.setdefault(name, []).append([_number_or_nan(r.get(name)) for r in rows])
        series.setdefault("conjuncts", []).append(
            [
                _formula_measures(r["formula"]).get("conjuncts", math.nan)
                if isinstance(r.get("formula"), str)
                else math.nan
                for r in rows
            ]
        )
    return curves


def _number_or_nan(value: Any) -> float:
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else math.nan


def _short(value: float) -> str:
    return f"{value:.3g}" if abs(value) < 1000 else f"{value:.0f}"

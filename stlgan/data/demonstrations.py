"""The :class:`Demonstrations` type: labelled trajectories, validated when they are made.

Every array must be finite. Feature names must be names a formula can use: the grammar's
identifiers (``[A-Za-z_][A-Za-z0-9_]*``) minus its keywords (``and``, ``G``, ``true``, ...), checked
with :func:`stlgan.formula.parser.signal_name_problem`, so ``infer`` can never print a formula that
``fmt`` and ``monitor`` would reject. ``meta`` nests at most :data:`MAX_META_DEPTH` levels and holds
integers of at most 64 bits and finite floats (docs/data.md, "Limits").

The file format is in :mod:`stlgan.data.npz`.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from stlgan.errors import SchemaError
from stlgan.formula.parser import signal_name_problem

__all__ = ["MAX_META_DEPTH", "MAX_META_INT", "Demonstrations", "concatenate"]

#: How deep ``meta`` may nest (objects and lists inside one another).
MAX_META_DEPTH = 32
#: The largest magnitude of an integer in ``meta`` (64-bit, as every consumer can hold it).
MAX_META_INT = 2**63 - 1
#: A system name: what ``stlgan envs`` lists (``navigation``, ``mujoco-pendulum``).
_ENV_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.:-]{0,99}")


@dataclass(frozen=True, eq=False)
class Demonstrations:
    """A batch of N labelled trajectories over T steps, checked on construction.

    Attributes:
        features: ``[N, T+1, D]`` float array (integers are converted to float64).
        feature_names: the D feature names, unique.
        labels: ``[N]`` int64 array of +1 / −1.
        states: optional ``[N, T+1, n]`` float array of system states.
        state_names: the n state names (required with ``states``, forbidden without).
        actions: optional ``[N, T, m]`` float array of the controls at steps ``0..T−1``.
        env: optional registered system name.
        meta: JSON-serialisable metadata. A list value with one entry per trajectory is kept
            aligned by :meth:`subset` and :func:`concatenate`.

    An empty batch (N = 0) is a valid value (e.g. ``negatives()`` of expert-only data), but it cannot
    be saved or loaded.

    Raises:
        SchemaError: any array of the wrong rank, mismatched sizes (quoted), NaN/inf (trace and
            step given), labels outside {1, −1}, duplicate or non-string names, meta not JSON.
    """

    features: np.ndarray
    feature_names: tuple[str, ...]
    labels: np.ndarray
    states: np.ndarray | None = None
    state_names: tuple[str, ...] | None = None
    actions: np.ndarray | None = None
    env: str | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        features = _float_array("features", self.features, rank=3, layout="[N, T+1, D]")
        n, steps, dims = features.shape
        if steps == 0:
            raise SchemaError(f"'features' has shape {list(features.shape)}: no time steps (T+1 = 0)")
        if dims == 0:
            raise SchemaError(f"'features' has shape {list(features.shape)}: no feature columns (D = 0)")
        names = _names("feature_names", self.feature_names, dims, f"the D = {dims} columns of 'features'")
        for index, name in enumerate(names):
            problem = signal_name_problem(name)
            if problem is not None:
                raise SchemaError(
                    f"'feature_names'[{index}]: {problem}, so no formula could read that column; "
                    "rename the feature"
                )
        labels = _labels(self.labels, n)
        states, state_names = None, None
        if self.states is not None:
            states = _float_array("states", self.states, rank=3, layout="[N, T+1, n]")
            if states.shape[:2] != (n, steps):
                raise SchemaError(
                    f"'states' has shape {list(states.shape)}, expected [N, T+1, n] = [{n}, {steps}, n] "
                    f"to match 'features' {list(features.shape)}"
                )
            if self.state_names is None:
                raise SchemaError("'states' is given without 'state_names'")
            state_names = _names(
                "state_names",
                self.state_names,
                states.shape[2],
                f"the n = {states.shape[2]} columns of 'states'",
            )
        elif self.state_names is not None:
            raise SchemaError("'state_names' is given without 'states'")
        actions = None
        if self.actions is not None:
            actions = _float_array("actions", self.actions, rank=3, layout="[N, T, m]")
            if actions.shape[:2] != (n, steps - 1):
                raise SchemaError(
                    f"'actions' has shape {list(actions.shape)}, expected [N, T, m] = [{n}, {steps - 1}, m] "
                    f"(one action per step before the last) to match 'features' {list(features.shape)}"
                )
        if self.env is not None and (not isinstance(self.env, str) or not _ENV_NAME.fullmatch(self.env)):
            shown = repr(self.env)[:60]
            raise SchemaError(
                "'env' must be a system name: a non-empty string of letters, digits, '_', '.', ':' "
                f"and '-' (100 at most), got {shown}"
            )
        if not isinstance(self.meta, dict):
            raise SchemaError(f"'meta' must be a JSON object (dict), got {type(self.meta).__name__}")
        _check_meta(self.meta)
        try:
            json.dumps(self.meta, allow_nan=False)
        except (TypeError, ValueError) as exc:  # pragma: no cover - _check_meta refuses these first
            raise SchemaError(f"'meta' is not JSON-serialisable: {exc}") from None
        for name, value in (
            ("features", features),
            ("feature_names", names),
            ("labels", labels),
            ("states", states),
            ("state_names", state_names),
            ("actions", actions),
        ):
            object.__setattr__(self, name, value)

    # ----------------------------------------------------------------------------------------
    # Sizes and views

    def __len__(self) -> int:
        return int(self.features.shape[0])

    @property
    def horizon(self) -> int:
        """T: the number of steps (each trajectory has T+1 samples)."""
        return int(self.features.shape[1]) - 1

    @property
    def n_positive(self) -> int:
        return int(np.count_nonzero(self.labels == 1))

    @property
    def n_negative(self) -> int:
        return int(np.count_nonzero(self.labels == -1))

    def subset(self, indices: Sequence[int] | np.ndarray) -> Demonstrations:
        """The trajectories at ``indices`` (integer positions or a boolean mask ``[N]``), in that order."""
        index = np.asarray(indices)
        if index.dtype == bool:
            if index.shape != (len(self),):
                raise SchemaError(f"a boolean mask must have shape [{len(self)}], got {list(index.shape)}")
            index = np.flatnonzero(index)
        elif index.size == 0:
            index = index.astype(np.int64)
        elif index.dtype.kind not in "iu":
            raise SchemaError(f"subset indices must be integers or a boolean mask, got dtype {index.dtype}")
        if index.size and (index.min() < -len(self) or index.max() >= len(self)):
            raise SchemaError(f"subset index out of range for {len(self)} trajectories")
        meta = {
            key: [value[i] for i in index.tolist()] if _per_trace(value, len(self)) else value
            for key, value in self.meta.items()
        }
        return Demonstrations(
            features=self.features[index],
            feature_names=self.feature_names,
            labels=self.labels[index],
            states=None if self.states is None else self.states[index],
            state_names=self.state_names,
            actions=None if self.actions is None else self.actions[index],
            env=self.env,
            meta=meta,
        )

    def positives(self) -> Demonstrations:
        """The trajectories labelled +1 (possibly none)."""
        return self.subset(self.labels == 1)

    def negatives(self) -> Demonstrations:
        """The trajectories labelled −1 (possibly none)."""
        return self.subset(self.labels == -1)

    # ----------------------------------------------------------------------------------------
    # Construction helpers

    @classmethod
    def from_arrays(
        cls,
        features: Any,
        feature_names: Iterable[str],
        labels: Any = None,
        *,
        states: Any = None,
        state_names: Iterable[str] | None = None,
        actions: Any = None,
        env: str | None = None,
        meta: dict[str, Any] | None = None,
    ) -> Demonstrations:
        """Build from array-likes (lists, tensors via ``np.asarray``); ``labels=None`` means all +1."""
        feature_array = np.asarray(features)
        if labels is None:
            labels = np.ones(feature_array.shape[0] if feature_array.ndim else 0, dtype=np.int64)
        return cls(
            features=feature_array,
            feature_names=tuple(feature_names),
            labels=np.asarray(labels),
            states=None if states is None else np.asarray(states),
            state_names=None if state_names is None else tuple(state_names),
            actions=None if actions is None else np.asarray(actions),
            env=env,
            meta=dict(meta or {}),
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Demonstrations):
            return NotImplemented
        return (
            self.feature_names == other.feature_names
            and self.state_names == other.state_names
            and self.env == other.env
            and self.meta == other.meta
            and _same(self.features, other.features)
            and _same(self.labels, other.labels)
            and _same(self.states, other.states)
            and _same(self.actions, other.actions)
        )

    __hash__ = None  # type: ignore[assignment]  # arrays are mutable: no hashing

    def __repr__(self) -> str:
        parts = [
            f"n={len(self)} (+{self.n_positive}/-{self.n_negative})",
            f"T={self.horizon}",
            f"features={list(self.feature_names)}",
        ]
        if self.states is not None:
            parts.append(f"states={self.states.shape[2]}")
        if self.actions is not None:
            parts.append(f"actions={self.actions.shape[2]}")
        if self.env:
            parts.append(f"env={self.env!r}")
        return f"Demonstrations({', '.join(parts)})"


def concatenate(parts: Sequence[Demonstrations]) -> Demonstrations:
    """The trajectories of every part, in order.

    All parts must share feature names, state names, horizon, and have states/actions either all
    present or all absent. ``env`` must agree (parts without one adopt the others'). ``meta`` is the
    first part's, except that list values with one entry per trajectory in every part are joined.

    Raises:
        SchemaError: no parts, or parts that do not fit together (the difference is named).
    """
    if not parts:
        raise SchemaError("concatenate needs at least one Demonstrations")
    first = parts[0]
    envs = {part.env for part in parts if part.env is not None}
    if len(envs) > 1:
        raise SchemaError(f"cannot concatenate demonstrations of different systems: {sorted(envs)}")
    for index, part in enumerate(parts[1:], start=1):
        for what, mine, theirs in (
            ("feature names", first.feature_names, part.feature_names),
            ("state names", first.state_names, part.state_names),
            ("horizon T", first.horizon, part.horizon),
            ("actions present", first.actions is not None, part.actions is not None),
        ):
            if mine != theirs:
                raise SchemaError(f"cannot concatenate: part {index} has {what} {theirs}, part 0 has {mine}")
        if (
            first.actions is not None
            and part.actions is not None
            and first.actions.shape[2] != part.actions.shape[2]
        ):
            raise SchemaError(
                f"cannot concatenate: part {index} has {part.actions.shape[2]} action columns, "
                f"part 0 has {first.actions.shape[2]}"
            )
    meta = dict(first.meta)
    for key in first.meta:
        if all(_per_trace(part.meta.get(key), len(part)) for part in parts):
            meta[key] = [item for part in parts for item in part.meta[key]]

    def joined(arrays: list[np.ndarray | None]) -> np.ndarray | None:
        present = [array for array in arrays if array is not None]
        return np.concatenate(present, axis=0) if present else None

    return Demonstrations(
        features=np.concatenate([part.features for part in parts], axis=0),
        feature_names=first.feature_names,
        labels=np.concatenate([part.labels for part in parts], axis=0),
        states=joined([part.states for part in parts]),
        state_names=first.state_names,
        actions=joined([part.actions for part in parts]),
        env=next(iter(envs), None),
        meta=meta,
    )


# --------------------------------------------------------------------------------------------
# Checks


def _float_array(key: str, value: Any, *, rank: int, layout: str) -> np.ndarray:
    array = np.asarray(value)
    if array.dtype.kind not in "fiu":
        raise SchemaError(f"{key!r} must be a float array {layout}, got dtype {array.dtype}")
    if array.ndim != rank:
        raise SchemaError(f"{key!r} has shape {list(array.shape)} (rank {array.ndim}), expected {layout}")
    if array.dtype.kind != "f":
        array = array.astype(np.float64)
    finite = np.isfinite(array)
    if not finite.all():
        trace, step, column = (int(i) for i in np.argwhere(~finite)[0])
        raise SchemaError(
            f"{key!r} is {array[trace, step, column]} at trace {trace}, time step {step}, column {column}; "
            "every value must be finite"
        )
    return array


def _names(key: str, value: Any, count: int, what: str) -> tuple[str, ...]:
    if isinstance(value, str):
        raise SchemaError(f"{key!r} must be a list of names, got the single string {value!r}")
    names = tuple(value)
    for name in names:
        if not isinstance(name, str) or not name:
            raise SchemaError(f"{key!r} must hold non-empty strings, got {name!r}")
    if len(names) != count:
        raise SchemaError(f"{key!r} has {len(names)} names {list(names)} but {what} need {count}")
    duplicates = sorted({name for name in names if names.count(name) > 1})
    if duplicates:
        raise SchemaError(f"{key!r} has duplicate names: {', '.join(duplicates)}")
    return names


def _labels(value: Any, n: int) -> np.ndarray:
    array = np.asarray(value)
    if array.ndim != 1 or array.shape[0] != n:
        raise SchemaError(
            f"'labels' has shape {list(array.shape)}, expected [N] = [{n}] (one per trajectory)"
        )
    if array.dtype.kind not in "fiu":
        raise SchemaError(f"'labels' must be integers +1/-1, got dtype {array.dtype}")
    valid = (array == 1) | (array == -1)
    if not valid.all():
        index = int(np.flatnonzero(~valid)[0])
        raise SchemaError(f"'labels' must be +1 or -1, got {array[index].item()!r} at trajectory {index}")
    return array.astype(np.int64)


def _check_meta(meta: dict[str, Any]) -> None:
    """Check ``meta`` without recursion: JSON types only, at most :data:`MAX_META_DEPTH` deep,
    integers within 64 bits, finite floats, string keys, valid Unicode.

    Raises:
        SchemaError: the first problem, with its path (``meta.system.dt``).
    """
    stack: list[tuple[Any, str, int]] = [(meta, "meta", 1)]
    while stack:
        value, where, depth = stack.pop()
        if isinstance(value, dict | list | tuple):
            if depth > MAX_META_DEPTH:
                raise SchemaError(f"'meta' nests more than {MAX_META_DEPTH} levels deep (at {where})")
            if isinstance(value, dict):
                for key, item in value.items():
                    if not isinstance(key, str):
                        raise SchemaError(f"{where} has a key {key!r} that is not a string")
                    _check_unicode(key, f"a key of {where}")
                    stack.append((item, f"{where}.{key}"[:200], depth + 1))
            else:
                stack.extend((item, f"{where}[{index}]", depth + 1) for index, item in enumerate(value))
        elif isinstance(value, bool) or value is None:
            continue
        elif isinstance(value, int):
            if abs(value) > MAX_META_INT:
                raise SchemaError(
                    f"{where} is an integer of {value.bit_length()} bits; meta integers must fit in 64 bits"
                )
        elif isinstance(value, float):
            if value != value or value in (float("inf"), float("-inf")):
                raise SchemaError(f"{where} is {value}; meta numbers must be finite")
        elif isinstance(value, str):
            _check_unicode(value, where)
        else:
            raise SchemaError(
                f"{where} holds a value of type {type(value).__name__}, which is not JSON "
                "(meta holds objects, lists, strings, numbers, true/false and null)"
            )


def _check_unicode(text: str, where: str) -> None:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError as exc:
        raise SchemaError(f"{where} holds an invalid character {text[exc.start]!r}") from None


def _per_trace(value: Any, n: int) -> bool:
    """A meta value with one entry per trajectory (kept aligned by subset/concatenate)."""
    return isinstance(value, list) and len(value) == n and n > 0


def _same(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    if a is None or b is None:
        return a is b
    return a.shape == b.shape and bool(np.array_equal(a, b))

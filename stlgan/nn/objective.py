"""The policy's objective: a conjunction of frozen robustness modules over a system's features.

Each conjunct maps signals ``[B, T+1, D_k] → [B]`` (smooth robustness): a trained TLINet
(:class:`~stlgan.nn.inference_model.InferenceModel`, whose frozen rules enter as conjuncts of
their own), or a compiled formula (:class:`~stlgan.nn.compile.CompiledFormula`). Policy training
(:mod:`stlgan.train.policy`) ascends it; the losses built on it live there too.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from typing import Protocol

import torch
from torch import nn

from stlgan.errors import SignalError
from stlgan.formula import to_string
from stlgan.formula.ast import Formula
from stlgan.formula.edit import top_level_conjuncts
from stlgan.nn.compile import compile_formula
from stlgan.nn.inference_model import InferenceModel


class FeatureSource(Protocol):
    """What an objective needs of a system (:class:`stlgan.envs.base.System` has both)."""

    @property
    def feature_names(self) -> Sequence[str]: ...

    @property
    def horizon(self) -> int: ...


class Objective(nn.Module):
    """A conjunction of frozen robustness modules over a system's features.

    Each conjunct is any module mapping signals ``[B, T+1, D_k] → [B]`` (smooth robustness);
    ``columns[k]`` selects (by name) the system features it reads, in the order it expects.
    """

    def __init__(
        self,
        conjuncts: Sequence[nn.Module],
        columns: Sequence[Sequence[int]],
        labels: Sequence[str],
        is_rule: Sequence[bool] | None = None,
    ):
        super().__init__()
        if not conjuncts:
            raise ValueError("an objective needs at least one formula or model")
        self.conjuncts = nn.ModuleList(conjuncts)
        self.columns = [list(c) for c in columns]
        self.labels = list(labels)
        self.is_rule = [bool(r) for r in is_rule] if is_rule is not None else [False] * len(self.conjuncts)

    def weights(self, rule_weight: float) -> torch.Tensor:
        """``[K]`` hinge weights: ``rule_weight`` for the rules, 1 for everything else."""
        return torch.tensor([rule_weight if r else 1.0 for r in self.is_rule])

    @contextlib.contextmanager
    def frozen(self) -> Iterator[None]:
        """Freeze the conjuncts' parameters while the policy trains; restore their flags after.

        (A model trained further by the adversarial loop must come back trainable.)
        """
        flags = [(p, p.requires_grad) for p in self.parameters()]
        for parameter, _ in flags:
            parameter.requires_grad_(False)
        try:
            yield
        finally:
            for parameter, flag in flags:
                parameter.requires_grad_(flag)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """Smooth robustness of each conjunct: features ``[B, T+1, D]`` → ``[K, B]``."""
        values = []
        every = list(range(features.shape[-1]))
        for module, cols in zip(self.conjuncts, self.columns, strict=True):
            dtype = _module_dtype(module)
            # A conjunct over every feature in order (a compiled formula) reads them as they are:
            # no gather per conjunct, and no scatter of its gradient back.
            signals = features if cols == every else features[..., cols]
            values.append(module(signals.to(dtype)).to(features.dtype))
        return torch.stack(values)


def _module_dtype(module: nn.Module) -> torch.dtype:
    for tensor in (*module.parameters(), *module.buffers()):
        if tensor.is_floating_point():
            return tensor.dtype
    return torch.float32


def _columns(feature_names: Sequence[str], wanted: Sequence[str], what: str) -> list[int]:
    unknown = [n for n in wanted if n not in feature_names]
    if unknown:
        raise SignalError(
            f"{what} uses signal(s) {', '.join(unknown)} that the system does not have; "
            f"known signals: {', '.join(feature_names)}"
        )
    return [list(feature_names).index(n) for n in wanted]


def build_objective(
    system: FeatureSource,
    models: Sequence[InferenceModel] = (),
    formulas: Sequence[Formula] = (),
    rules: Sequence[Formula] = (),
) -> Objective:
    """Conjoin trained inference models, formulas and rules into one objective over ``system``'s features.

    Formulas and rules are compiled (frozen, float32) against the system's feature names, one
    conjunct per top-level conjunct; models are bound to the system's features by their own
    ``feature_names`` and enter as their network plus each of their frozen rules. ``rules`` are
    flagged so that the hinge weighs them by :attr:`PolicyConfig.rule_weight`.

    Raises:
        SignalError: a formula or model names a signal the system does not have.
        EvaluationError: a formula has a window that starts past the end of the system's episodes.
    """
    names = tuple(system.feature_names)
    conjuncts: list[nn.Module] = []
    columns: list[list[int]] = []
    labels: list[str] = []
    is_rule: list[bool] = []
    for model in models:
        model_names = tuple(model.feature_names)
        model_columns = _columns(names, model_names, "the inference model")
        # A model with frozen rules enters as its network plus each rule, so that the hinge
        # pulls on every part that fails rather than only on the current minimum.
        model_rules = list(model.rules)
        parts: list[tuple[nn.Module, str, bool]] = [
            (NetworkPart(model), "model", False) if model_rules else (model, "model", False)
        ]
        # A model's rules weigh as much as its network: they may be earlier iterations'
        # learned formulas; requirements come in as ``rules`` (and the loop flags its config's).
        parts += [
            (rule, to_string(formula), False)
            for rule, formula in zip(model_rules, model.rule_formulas, strict=True)
        ]
        for module, label, flag in parts:
            conjuncts.append(module)
            columns.append(model_columns)
            labels.append(label)
            is_rule.append(flag)
    given = [(formula, False) for formula in formulas] + [(rule, True) for rule in rules]
    for formula, flag in given:
        for part in top_level_conjuncts(formula):
            compiled = compile_formula(part, names, dtype=torch.float32)
            # A window that starts past the episode's end is an error the user must see now, not
            # at the first training step: evaluate once on a dummy episode of the system's length.
            compiled(torch.zeros(1, int(system.horizon) + 1, len(names), dtype=torch.float32))
            conjuncts.append(compiled)
            columns.append(list(range(len(names))))
            labels.append(to_string(part))
            is_rule.append(flag)
    return Objective(conjuncts, columns, labels, is_rule)


class NetworkPart(nn.Module):
    """The learned network of an :class:`InferenceModel` alone (smooth robustness, no rules)."""

    def __init__(self, model: InferenceModel):
        super().__init__()
        self.model = model
        self.feature_names = model.feature_names

    def forward(self, signals: torch.Tensor) -> torch.Tensor:
        tlinet = self.model.tlinet
        return tlinet(tlinet.check_signals(signals))

"""The inference model: a learned TLINet conjoined with frozen, compiled rule formulas.

This is the paper's ``φ_θ ∧ φ_sl``: the TLINet part is trained, the rules (for instance a speed
limit added by a person) are compiled with :func:`stlgan.nn.compile.compile_formula` and never
change (``requires_grad=False``). The model's smooth robustness is the sparse-softmax minimum of
the parts (sound), its hard robustness the exact minimum, and it decodes to ``decoded ∧ rules``.

Files: :meth:`InferenceModel.save` writes one ``stlgan.tlinet`` bundle (tensors loaded with
``weights_only=True`` plus JSON metadata: config, feature names, normalisation, decoded formula,
rule formulas, metrics); :meth:`InferenceModel.load` refuses anything else with an ArtifactError.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import torch
from torch import nn

from stlgan.errors import ArtifactError, ConfigError, StlganError
from stlgan.formula.ast import TRUE, Formula
from stlgan.nn.config import TLINetConfig
from stlgan.nn.decode import conjoin, decode_tlinet
from stlgan.nn.smooth import minimum_beta_h, sparse_softmax_min
from stlgan.nn.tlinet import TLINet

BUNDLE_KIND = "stlgan.tlinet"


class InferenceModel(nn.Module):
    """Learned TLINet ∧ frozen rules.

    Args:
        config: the TLINet structure and hyper-parameters.
        feature_names: the D feature names the columns of the signals carry.
        rules: formulas (compiled here) or already compiled ``CompiledFormula`` modules, conjoined
            with the network; their parameters are frozen.
        generator: seeds the network's random initialisation.

    Attributes:
        tlinet: the learned network.
        rules: the compiled rule modules (frozen).
        rule_formulas: the rules as formulas.
        decode_masks: operand selections after pruning (one ``[m, n]`` bool per Boolean layer), or
            None to decode with ``p ≥ 0.5``.
        meta: metadata read back by :meth:`load` (empty for a new model).
    """

    def __init__(
        self,
        config: TLINetConfig,
        feature_names: Sequence[str],
        rules: Sequence[Any] = (),
        *,
        generator: torch.Generator | None = None,
    ):
        super().__init__()
        names = tuple(str(n) for n in feature_names)
        if len(names) != config.n_features:
            raise ConfigError(
                f"the config has n_features = {config.n_features} but {len(names)} feature names were given"
            )
        if len(set(names)) != len(names):
            raise ConfigError(f"feature names must be distinct, got {list(names)}")
        self.feature_names = names
        self.tlinet = TLINet(config, generator=generator)
        # ``true`` is neutral in a conjunction, and its +inf robustness would turn the smooth
        # minimum's gradient into NaN, so it is left out.
        compiled = [self._compile_rule(rule) for rule in rules if not _is_true(rule)]
        self.rules = nn.ModuleList(compiled)
        self.rule_formulas: tuple[Formula, ...] = tuple(rule.formula for rule in compiled)  # type: ignore[misc]
        for parameter in self.rules.parameters():
            parameter.requires_grad_(False)
        self.decode_masks: list[torch.Tensor] | None = None
        self.meta: dict[str, Any] = {}

    @property
    def config(self) -> TLINetConfig:
        return self.tlinet.config

    def _compile_rule(self, rule: Any) -> Any:
        compiled: Any
        if isinstance(rule, Formula):
            from stlgan.nn.compile import compile_formula

            compiled = compile_formula(rule, self.feature_names, dtype=self.tlinet.dtype)
        elif isinstance(rule, nn.Module) and isinstance(getattr(rule, "formula", None), Formula):
            compiled = rule
            if tuple(compiled.feature_names) != self.feature_names:
                raise ConfigError(
                    f"rule {compiled.formula} is compiled for features {list(compiled.feature_names)}, "
                    f"not {list(self.feature_names)}"
                )
        else:
            raise TypeError(f"a rule must be a Formula or a CompiledFormula, got {type(rule).__name__}")
        needed = getattr(compiled, "horizon_needed", 0)
        if needed > self.tlinet.horizon:
            raise StlganError(
                f"rule {compiled.formula} looks {needed} steps ahead, "
                f"past the horizon T = {self.tlinet.horizon}"
            )
        return compiled

    # ------------------------------------------------------------------------------------ forward
    def forward(self, signals: torch.Tensor, *, hard: bool = False) -> torch.Tensor:
        """Robustness ``[B]`` of signals ``[B, T+1, D]``.

        Soft: the sparse-softmax minimum of the network's and the rules' smooth robustness (sound:
        its sign is the sign of the exact minimum). Hard: the exact robustness of :meth:`decode`.
        """
        return self.network_and_model(signals, hard=hard)[1]

    def network_and_model(
        self, signals: torch.Tensor, *, hard: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(network, model)`` robustness ``[B]`` each: the learned network alone, and ∧ the rules."""
        signals = self.tlinet.check_signals(signals)
        learned = self.tlinet(signals, hard=hard, masks=self.decode_masks if hard else None)
        if not len(self.rules):
            return learned, learned
        parts = torch.stack(
            [learned] + [rule(signals, hard=hard).to(learned.dtype) for rule in self.rules], -1
        )
        if hard:
            return learned, parts.amin(-1)
        beta = max(self.tlinet.beta, 1.05 * minimum_beta_h(parts.shape[-1]) / self.tlinet.h)
        return learned, sparse_softmax_min(parts, 1.0, beta, self.tlinet.h)

    def rule_robustness(self, signals: torch.Tensor) -> torch.Tensor | None:
        """Exact robustness ``[B]`` of the conjunction of the rules, or None without rules."""
        if not len(self.rules):
            return None
        signals = self.tlinet.check_signals(signals)
        return torch.stack([rule(signals, hard=True).to(signals.dtype) for rule in self.rules], -1).amin(-1)

    def decode(self) -> Formula:
        """The model's formula: the decoded network (pruned, if it was) ∧ the rules."""
        learned = decode_tlinet(self.tlinet, self.feature_names, self.decode_masks)
        return conjoin([learned, *self.rule_formulas])

    def learned_formula(self) -> Formula:
        """The decoded network alone (without the rules)."""
        return decode_tlinet(self.tlinet, self.feature_names, self.decode_masks)

    # -------------------------------------------------------------------------------------- files
    def save(self, path: str | os.PathLike[str], meta: dict[str, Any] | None = None) -> None:
        """Write the model as one ``stlgan.tlinet`` bundle, atomically.

        Args:
            path: destination file.
            meta: extra JSON-serialisable metadata (e.g. ``{"metrics": {...}}``), stored alongside
                the config, feature names, normalisation, decoded formula and rule formulas.
        """
        from stlgan.artifacts import save_bundle

        state = {f"tlinet.{k}": v for k, v in self.tlinet.state_dict().items()}
        for i, mask in enumerate(self.decode_masks or []):
            state[f"decode_mask.{i}"] = mask.to(torch.bool)
        pred = self.tlinet.predicates
        payload = {
            **(meta or {}),
            "config": self.config.to_dict(),
            "feature_names": list(self.feature_names),
            "normalisation": {"offset": pred.offset.tolist(), "scale": pred.scale.tolist()},
            "formula": _ascii(self.decode()),
            "learned_formula": _ascii(self.learned_formula()),
            "rules": [_ascii(rule) for rule in self.rule_formulas],
        }
        save_bundle(path, BUNDLE_KIND, state, payload)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> InferenceModel:
        """Read a model written by :meth:`save`; its metadata is in ``model.meta``.

        Raises:
            ArtifactError: missing, corrupt, foreign or hostile file, or inconsistent contents.
        """
        import warnings

        from stlgan.artifacts import load_bundle

        with warnings.catch_warnings():  # torch warns about foreign pickles; the error says it all
            warnings.simplefilter("ignore")
            state, meta = load_bundle(path, BUNDLE_KIND)
        try:
            config = TLINetConfig.from_dict(meta["config"], where="stored config")
            names = meta["feature_names"]
            rule_texts = list(meta.get("rules", []))
        except (KeyError, TypeError, ConfigError) as exc:
            raise ArtifactError(f"{path}: damaged model metadata ({exc})") from None
        rules: list[Formula] = []
        if rule_texts:
            from stlgan.formula import parse

            try:
                rules = [parse(text, source=f"{path}: rule") for text in rule_texts]
            except StlganError as exc:
                raise ArtifactError(f"{path}: damaged rule formula ({exc})") from None
        try:
            model = cls(config, names, rules)
            own = {k[len("tlinet.") :]: v for k, v in state.items() if k.startswith("tlinet.")}
            model.tlinet.load_state_dict(own, strict=True)
            mask_keys = sorted(
                (k for k in state if k.startswith("decode_mask.")), key=lambda k: int(k.split(".")[1])
            )
            if mask_keys:
                masks = [state[k].to(torch.bool) for k in mask_keys]
                shapes = [tuple(layer.p.shape) for layer in model.tlinet.boolean]
                if [tuple(m.shape) for m in masks] != shapes:
                    raise ValueError(
                        f"decode masks of shapes {[tuple(m.shape) for m in masks]}, expected {shapes}"
                    )
                model.decode_masks = masks
        except (RuntimeError, ValueError, TypeError, StlganError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise ArtifactError(
                f"{path}: the stored tensors do not match the stored config ({first})"
            ) from None
        model.meta = meta
        return model


def _ascii(formula: Formula) -> str:
    from stlgan.formula import to_string

    return to_string(formula, "ascii")


def _is_true(rule: Any) -> bool:
    """Whether a rule (a formula or a compiled one) is the constant ``true``."""
    formula = rule if isinstance(rule, Formula) else getattr(rule, "formula", None)
    return formula == TRUE

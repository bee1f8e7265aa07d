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

import math
import os
import warnings
from collections.abc import Sequence
from typing import Any

import torch
from torch import nn

from stlgan.artifacts import load_bundle, save_bundle
from stlgan.errors import ArtifactError, ConfigError, StlganError
from stlgan.formula import parse, to_string
from stlgan.formula.ast import TRUE, Always, Eventually, Formula, Until
from stlgan.formula.edit import conjoin
from stlgan.nn.compile import CompiledFormula, compile_formula
from stlgan.nn.config import TLINetConfig
from stlgan.nn.decode import decode_tlinet
from stlgan.nn.smooth import minimum_beta_h, sparse_softmax_min
from stlgan.nn.tlinet import TLINet, torch_dtype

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
        rules: Sequence[Formula | CompiledFormula] = (),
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

    def _compile_rule(self, rule: object) -> CompiledFormula:
        compiled: Any
        if isinstance(rule, Formula):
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
        state = {f"tlinet.{k}": v for k, v in self.tlinet.state_dict().items()}
        for i, mask in enumerate(self.decode_masks or []):
            state[f"decode_mask.{i}"] = mask.to(torch.bool)
        pred = self.tlinet.predicates
        payload = {
            **(meta or {}),
            "config": self.config.to_dict(),
            "feature_names": list(self.feature_names),
            "normalisation": {"offset": pred.offset.tolist(), "scale": pred.scale.tolist()},
            "formula": to_string(self.decode(), "ascii"),
            "learned_formula": to_string(self.learned_formula(), "ascii"),
            "rules": [to_string(rule, "ascii") for rule in self.rule_formulas],
        }
        save_bundle(path, BUNDLE_KIND, state, payload)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> InferenceModel:
        """Read a model written by :meth:`save`; its metadata is in ``model.meta``.

        The whole bundle is checked against its schema before anything is built (see
        :func:`check_bundle`): a file that passes the checksum but holds impossible values (a
        predicate reading a feature that does not exist, an inverted window, a NaN threshold, a
        horizon of 10¹², a rule that is not a formula) is refused, not half-used.

        Raises:
            ArtifactError: missing, corrupt, foreign or hostile file, or inconsistent contents.
        """
        with warnings.catch_warnings():  # torch warns about foreign pickles; the error says it all
            warnings.simplefilter("ignore")
            state, meta = load_bundle(path, BUNDLE_KIND)
        config, names, rules, masks = check_bundle(path, state, meta)
        try:
            model = cls(config, names, rules)
            own = {k[len("tlinet.") :]: v for k, v in state.items() if k.startswith("tlinet.")}
            model.tlinet.load_state_dict(own, strict=True)
        except (RuntimeError, ValueError, TypeError, StlganError) as exc:
            first = str(exc).strip().splitlines()[0][:300] if str(exc).strip() else type(exc).__name__
            raise ArtifactError(
                f"{path}: the stored tensors do not match the stored config ({first})"
            ) from None
        model.decode_masks = masks
        model.meta = meta
        return model


MAX_MODEL_HORIZON = 100_000
"""The longest horizon T a stored model may have (windows are ``[P, T+1]`` tensors)."""
MAX_WINDOW_ELEMENTS = 2**25
"""At most this many window weights ``P·(T+1)`` per temporal layer (256 MiB in float64)."""
MAX_RULE_CHARS = 100_000
"""The longest rule formula text a model file may carry."""
_RANGE_TOLERANCE = 1e-6


def check_bundle(
    path: str | os.PathLike[str], state: dict[str, torch.Tensor], meta: dict[str, Any]
) -> tuple[TLINetConfig, list[str], list[Formula], list[torch.Tensor] | None]:
    """Validate a ``stlgan.tlinet`` bundle's contents against its schema, building nothing.

    Checked: the metadata's types (``config`` a valid TLINet config within the size limits above,
    with finite numbers; ``feature_names`` ``n_features`` distinct strings; ``rules`` a list of
    formula texts that parse and look no further ahead than the horizon), then the tensors: exactly
    the names the config implies, each with the config's shape and dtype, every float finite,
    predicate coordinates equal to the config's (so within ``[0, D)``), non-zero coordinate gains,
    positive scales, windows with ``0 ≤ t1 ≤ t2 ≤ T``, types κ and activations p in [0, 1], and
    decode masks (all or none) shaped like p.

    Returns:
        ``(config, feature_names, rules, decode_masks)``.

    Raises:
        ArtifactError: naming the file and the first field that is wrong.
    """

    def bad(what: str) -> ArtifactError:
        return ArtifactError(f"{path}: damaged model file: {what}")

    if not isinstance(meta.get("config"), dict):
        raise bad("metadata field 'config' is missing or not a mapping")
    try:
        config = TLINetConfig.from_dict(meta["config"], where="stored config")
    except (ConfigError, TypeError, ValueError, OverflowError) as exc:
        raise bad(str(exc)[:300]) from None
    for name, value in config.to_dict().items():  # (the config refuses non-finite numbers too)
        if isinstance(value, float) and not math.isfinite(value):
            raise bad(f"config field {name} is {value}, expected a finite number")
    for i, layer in enumerate(config.temporal):
        if not math.isfinite(layer.tau):
            raise bad(f"config field temporal[{i}].tau is {layer.tau}, expected a finite number")
    horizon, n_features, n_predicates = config.horizon, config.n_features, config.predicate_count
    if horizon > MAX_MODEL_HORIZON:
        raise bad(f"horizon {_short(horizon)} is longer than the supported {MAX_MODEL_HORIZON} steps")
    if n_predicates * (horizon + 1) > MAX_WINDOW_ELEMENTS:
        raise bad(
            f"{_short(n_predicates)} predicates over {horizon + 1} samples exceed the supported "
            f"{MAX_WINDOW_ELEMENTS} window weights"
        )

    names = meta.get("feature_names")
    if not isinstance(names, list) or not all(isinstance(n, str) and 0 < len(n) <= 256 for n in names):
        raise bad("metadata field 'feature_names' must be a list of non-empty strings")
    if len(names) != n_features:
        raise bad(f"{len(names)} feature names for a config with n_features = {_short(n_features)}")
    if len(set(names)) != len(names):
        raise bad("metadata field 'feature_names' repeats a name")

    rule_texts = meta.get("rules", [])
    if not isinstance(rule_texts, list) or not all(
        isinstance(t, str) and len(t) <= MAX_RULE_CHARS for t in rule_texts
    ):
        raise bad(f"metadata field 'rules' must be a list of formula texts (≤ {MAX_RULE_CHARS} characters)")
    rules = [_stored_rule(path, text, i, horizon, bad) for i, text in enumerate(rule_texts)]

    expected = _expected_state(config)
    masks_found = sorted(k for k in state if k.startswith("decode_mask."))
    mask_names = [f"decode_mask.{j}" for j in range(len(config.boolean))]
    unknown = sorted(set(state) - set(expected) - set(mask_names))
    missing = sorted(set(expected) - set(state))
    if unknown or missing:
        parts = ([f"unexpected tensor(s) {', '.join(unknown[:5])}"] if unknown else []) + (
            [f"missing tensor(s) {', '.join(missing[:5])}"] if missing else []
        )
        raise bad(f"the stored tensors do not match the stored config ({'; '.join(parts)})")
    if masks_found and masks_found != sorted(mask_names):
        raise bad(f"decode masks {', '.join(masks_found[:5])}, expected all of {', '.join(mask_names)}")
    float_dtype = torch_dtype(config.dtype)
    for key, (shape, kind) in expected.items():
        tensor = state[key]
        dtype = float_dtype if kind == "float" else torch.long
        if tuple(tensor.shape) != shape or tensor.dtype != dtype:
            raise bad(f"tensor {key} is {_describe(tensor)}, expected {_dtype_name(dtype)}{list(shape)}")
        if kind == "float" and not bool(torch.isfinite(tensor).all()):
            raise bad(f"tensor {key} holds NaN or infinite values")

    def out_of(key: str, low: float | None, high: float | None, what: str) -> None:
        values = state[key]
        if values.numel() == 0:
            return
        if (low is not None and float(values.min()) < low - _RANGE_TOLERANCE) or (
            high is not None and float(values.max()) > high + _RANGE_TOLERANCE
        ):
            raise bad(f"tensor {key} {what}")

    coords = state["tlinet.predicates.coords"]
    if coords.tolist() != config.predicate_coords:
        raise bad(
            "tensor tlinet.predicates.coords does not match the config's predicate coordinates "
            f"(each must be a feature index in [0, {n_features - 1}])"
        )
    if config.predicate == "coordinate" and bool((state["tlinet.predicates.a"] == 0).any()):
        raise bad("tensor tlinet.predicates.a has a zero gain (a coordinate predicate's sign)")
    if bool((state["tlinet.predicates.scale"] <= 0).any()):
        raise bad("tensor tlinet.predicates.scale must be positive")
    for i in range(len(config.temporal)):
        t1, t2 = state[f"tlinet.temporal.{i}.t1"], state[f"tlinet.temporal.{i}.t2"]
        out_of(f"tlinet.temporal.{i}.t1", 0.0, float(horizon), f"has a window start outside [0, {horizon}]")
        out_of(f"tlinet.temporal.{i}.t2", 0.0, float(horizon), f"has a window end outside [0, {horizon}]")
        if bool((t1 > t2 + _RANGE_TOLERANCE).any()):
            raise bad(f"temporal layer {i} has an inverted window (a start after its end)")
        out_of(f"tlinet.temporal.{i}.kappa", 0.0, 1.0, "has an operator type outside [0, 1]")
    for j in range(len(config.boolean)):
        out_of(f"tlinet.boolean.{j}.p", 0.0, 1.0, "has an activation outside [0, 1]")
        out_of(f"tlinet.boolean.{j}.kappa", 0.0, 1.0, "has an operator type outside [0, 1]")
    masks = None
    if masks_found:
        masks = []
        for j, key in enumerate(mask_names):
            mask, shape = state[key], expected[f"tlinet.boolean.{j}.p"][0]
            if tuple(mask.shape) != shape or mask.dtype not in (torch.bool, torch.uint8):
                raise bad(f"tensor {key} is {_describe(mask)}, expected bool{list(shape)}")
            masks.append(mask.to(torch.bool))
    return config, list(names), rules, masks


def _expected_state(config: TLINetConfig) -> dict[str, tuple[tuple[int, ...], str]]:
    """Every tensor of a TLINet built from ``config``: name → (shape, "float" | "long")."""
    n, d = config.predicate_count, config.n_features
    expected: dict[str, tuple[tuple[int, ...], str]] = {
        "tlinet.epsilon": ((), "float"),
        "tlinet.predicates.a": ((n,) if config.predicate == "coordinate" else (n, d), "float"),
        "tlinet.predicates.b": ((n,), "float"),
        "tlinet.predicates.coords": ((n,), "long"),
        "tlinet.predicates.offset": ((d,), "float"),
        "tlinet.predicates.scale": ((d,), "float"),
    }
    for i in range(len(config.temporal)):
        for field_name in ("t1", "t2", "kappa"):
            expected[f"tlinet.temporal.{i}.{field_name}"] = ((n,), "float")
    widths = [n] + [layer.width for layer in config.boolean]
    for j in range(len(config.boolean)):
        expected[f"tlinet.boolean.{j}.p"] = ((widths[j + 1], widths[j]), "float")
        expected[f"tlinet.boolean.{j}.kappa"] = ((widths[j + 1],), "float")
    return expected


def _stored_rule(path: Any, text: str, index: int, horizon: int, bad: Any) -> Formula:
    """Parse a stored rule; refuse it if it looks further ahead than the model's horizon."""
    try:
        rule = parse(text, source=f"{path}: rule {index + 1}")
    except StlganError as exc:
        raise bad(f"rule {index + 1} is not a formula ({str(exc).splitlines()[0][:300]})") from None
    except RecursionError:
        raise bad(f"rule {index + 1} is nested too deeply") from None
    # The furthest step any path of nested windows reads, computed without recursion.
    furthest = 0
    pending: list[tuple[Formula, int]] = [(rule, 0)]
    while pending:
        node, reach = pending.pop()
        if isinstance(node, Always | Eventually | Until) and node.interval is not None:
            reach += node.interval.end
        furthest = max(furthest, reach)
        if furthest > horizon:
            raise bad(
                f"rule {index + 1} looks {_short(furthest)}+ steps ahead, past the horizon T = {horizon}"
            )
        pending.extend((child, reach) for child in node.children())
    return rule


def _describe(tensor: torch.Tensor) -> str:
    return f"{_dtype_name(tensor.dtype)}{list(tensor.shape)}"


def _dtype_name(dtype: torch.dtype) -> str:
    return str(dtype).replace("torch.", "")


def _short(number: int) -> str:
    """An integer for a message, abbreviated when it is huge (a hostile file may hold 10⁴⁰⁰⁰)."""
    text = str(number) if abs(number) < 10**30 else f"about 10^{len(str(abs(number))) - 1}"
    return text


def _is_true(rule: Any) -> bool:
    """Whether a rule (a formula or a compiled one) is the constant ``true``."""
    formula = rule if isinstance(rule, Formula) else getattr(rule, "formula", None)
    return formula == TRUE

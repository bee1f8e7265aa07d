"""The training configs: policy training, behavioural cloning, the adversarial loop, learned dynamics."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BeforeValidator, Field, model_validator

from stlgan.config._base import ConfigModel, as_tuple
from stlgan.config.limits import (
    MAX_CONJUNCTS,
    MAX_EPOCHS,
    MAX_HIDDEN_SIZE,
    MAX_ITERATIONS,
    MAX_NUM_LAYERS,
    MAX_POLICY_BATCH,
    MAX_ROLLOUTS,
    MAX_STEPS,
)
from stlgan.config.tlinet import TLINetConfig, TLINetSettings

HiddenSize = Annotated[int, Field(ge=1, le=MAX_HIDDEN_SIZE)]
NumLayers = Annotated[int, Field(ge=1, le=MAX_NUM_LAYERS)]
PolicyBatch = Annotated[int, Field(ge=1, le=MAX_POLICY_BATCH)]


class PolicyConfig(ConfigModel):
    """Settings of policy training (``train-policy -c``, ``finetune -c``, an adversarial ``policy:``).

    Attributes:
        steps: Adam steps (each on a freshly sampled batch of rollouts).
        batch_size: rollouts per step.
        lr: Adam learning rate.
        objective: ``"hinge"``, ``"mean"`` or ``"expert"`` (see :mod:`stlgan.train.policy`;
            ``expert`` needs the demonstrations' features, ``reference_features``).
        margin: the hinge's target robustness.
        expert_quantile: the ``expert`` objective's target on each conjunct: this quantile of
            the demonstrations' robustness on it (0.5: the typical demonstration's).
        grad_clip: maximum gradient norm (0 = no clipping).
        hidden_size: LSTM units per layer for a new policy (paper: 64).
        num_layers: LSTM layers for a new policy (paper: 3).
        eval_every: every this many steps, score the policy on a fixed validation batch and keep
            the best one seen (0 = keep the last).
        eval_size: size of that validation batch.
        rule_weight: weight of the rules' hinge terms (``--add``, the adversarial config's) against
            the learned or given formulas' (1): a rule a person adds is a requirement, and where
            it conflicts with a learned conjunct (reach 28 m by t = 32 under a tightened speed
            limit) the rule must win. The ``mean`` objective ignores it.
        control_weight: weight ``w_u`` of a control-effort penalty added to the loss,
            ``w_u · mean_{j,t} Σ_i (u_i / ū_i)²`` with ``ū_i = max(|low_i|, |high_i|)`` (unit-free).
            Robustness is indifferent to *how* a formula is satisfied; the least-effort policy
            is the usual tie-breaker of STL control synthesis, and on systems whose cost counts
            effort (the MuJoCo reacher) it stops the policy from jerking. 0 (default): the
            paper's objective, robustness only.
        anchor_weight: with a warm start (``finetune``, a continued policy): weight ``w_a`` of
            ``w_a · mean_{j,t} Σ_i ((u_i − u⁰_i) / ū_i)²``, where ``u⁰`` are the starting policy's
            controls on the same states (teacher forcing) and ``ū_i`` as for ``control_weight``.
            The objective says nothing about much of what a policy does (the last steps after a
            learned ``G[0,52]``, a situation no conjunct mentions); without the anchor a
            fine-tune may change that freely, with it the policy keeps its old behaviour
            wherever the new objective does not ask for another. 0 (default): no anchor.
    """

    steps: int = Field(300, ge=1, le=MAX_STEPS)
    batch_size: PolicyBatch = 128
    lr: float = Field(3e-3, gt=0)
    objective: Literal["hinge", "mean", "expert"] = "hinge"
    margin: float = Field(0.1, ge=0)
    expert_quantile: float = Field(0.5, ge=0, le=1)
    grad_clip: float = Field(1.0, ge=0)
    hidden_size: HiddenSize = 64
    num_layers: NumLayers = 3
    eval_every: int = Field(25, ge=0)
    eval_size: PolicyBatch = 256
    rule_weight: float = Field(10.0, gt=0)
    control_weight: float = Field(0.0, ge=0)
    anchor_weight: float = Field(0.0, ge=0)


class BCConfig(ConfigModel):
    """Settings of behavioural cloning (``train-bc -c``: a file of these keys).

    Attributes:
        epochs: passes over the demonstrations.
        batch_size: demonstrations per Adam step.
        lr: Adam learning rate.
        hidden_size: LSTM units per layer (paper: 64).
        num_layers: LSTM layers (paper: 3).
        val_split: share of demonstrations held out to pick the best epoch (0 = keep the last).
    """

    epochs: int = Field(200, ge=1, le=MAX_EPOCHS)
    batch_size: PolicyBatch = 64
    lr: float = Field(3e-3, gt=0)
    hidden_size: HiddenSize = 64
    num_layers: NumLayers = 3
    val_split: float = Field(0.1, ge=0, lt=1)


class AdversarialConfig(ConfigModel):
    """Settings of the adversarial loop (``adversarial -c``: a YAML file with these keys).

    Attributes:
        iterations: number of iterations.
        boolean_layers: TLINet structure: 1 (navigation) or 2 (driving: an extra Boolean layer);
            used where ``inference.boolean`` is left out.
        inference: how TLINet is built and trained each iteration (:class:`TLINetSettings`: the
            keys of ``stlgan infer -c``; the data sizes come from the system).
        policy: how the policy is trained each iteration (:class:`PolicyConfig`).
        random_negatives: random-policy rollouts for iteration 0 (default: the number of positives).
        rollouts_per_iteration: policy rollouts added to the pool each iteration (default: the
            number of positives).
        rules: formulas (text) conjoined to the learned one as frozen rules (``φ_θ ∧ φ_sl``).
        warm_start_inference: continue training iteration ``k−1``'s TLINet (True) or start each
            iteration from TLINet's data-driven search initialisation on the current data (False).
        accumulate_formulas: counterexample-guided inference. Iteration ``k``'s model is
            ``φ_θ ∧ φ_{k−1} ∧ … ∧ φ_0 ∧ rules``, the earlier iterations' learned formulas frozen as
            rules, so the specification only ever tightens (every ``φ_j`` was fitted to hold on the
            positives) and the policy cannot forget a conjunct it once learned. TLINet starts from
            its search initialisation each iteration (it need not relearn what the frozen part
            says) and trains against the pool's negatives that still satisfy the frozen part —
            the counterexamples — topped up with a random sample of the others.
        conjunct_coverage: after each TLINet training, loosen every conjunct of the decoded
            formula until it accepts this share of the positives, in (0, 1] (conjunction-shaped
            networks only), so that accumulated conjuncts do not reject ever more of the expert's
            demonstrations; None keeps the trained thresholds.
        tighten_conjuncts: with ``conjunct_coverage``, also tighten the conjuncts that accept more
            than that share onto the demonstrations' envelope. TLINet puts a threshold halfway
            between positives and negatives, so a formula can be far looser than what the expert
            does (a fingertip "within 0.1 of the target" when the expert gets within 0.01), and a
            policy that satisfies it need not be expert-like; tightened, the formula says what
            the expert does.
        selection: which iteration ``best/`` holds: ``"dtw"`` (the paper: the highest DTW score)
            or ``"last"`` (the latest; natural with ``accumulate_formulas``, where the
            specification only tightens).
        policy_objective: what the policy maximises: ``"network"`` (the paper: the smooth TLINet
            ∧ rules) or ``"formula"`` (the decoded, pruned formula — the one printed — compiled
            into a frozen module, one hinge term per top-level conjunct).
        minimize_formula: every iteration, minimise the learned formula (with
            ``accumulate_formulas``: the new one ∧ the earlier kept conjuncts) against the
            positives and the whole negative pool (:func:`stlgan.formula.minimize.minimize`):
            drop what another conjunct implies, then every conjunct that rejects no negative
            the others accept, then tighten what stays. The iteration's ``formula.stl`` is the
            minimised formula ∧ ``rules`` (the rules are never removed), the policy trains on it,
            and only its conjuncts are frozen into the next iteration.
        minimize_tolerance: how much the misclassification rate on that data may rise with each
            removal, in [0, 1] (0: no trace is classified worse overall).
        minimize_tighten: the last step of the minimisation: move each remaining threshold
            towards the positives, keeping every positive the formula accepts.
        max_conjuncts: a size budget for the learned formula's top-level conjuncts (the rules
            not counted): past the tolerance the least useful ones are removed until at most
            this many remain; what they rejected comes back as counterexamples for the next
            iteration's TLINet. None: no budget. Needs ``minimize_formula``.
    """

    iterations: int = Field(8, ge=1, le=MAX_ITERATIONS)
    boolean_layers: int = Field(1, ge=1, le=2)
    inference: TLINetSettings = TLINetSettings()
    policy: PolicyConfig = PolicyConfig()
    random_negatives: int | None = Field(None, ge=1, le=MAX_ROLLOUTS)
    rollouts_per_iteration: int | None = Field(None, ge=1, le=MAX_ROLLOUTS)
    rules: Annotated[tuple[str, ...], BeforeValidator(as_tuple)] = ()
    warm_start_inference: bool = True
    # The counterexample-guided loop by default; the paper's is
    # ``accumulate_formulas: false, selection: dtw, policy_objective: network``.
    accumulate_formulas: bool = True
    conjunct_coverage: float | None = Field(None, gt=0, le=1)
    tighten_conjuncts: bool = False
    selection: Literal["dtw", "last"] = "last"
    policy_objective: Literal["network", "formula"] = "formula"
    minimize_formula: bool = True
    minimize_tolerance: float = Field(0.0, ge=0, le=1)
    minimize_tighten: bool = True
    max_conjuncts: int | None = Field(None, ge=1, le=MAX_CONJUNCTS)

    @model_validator(mode="after")
    def _budget_needs_minimisation(self) -> AdversarialConfig:
        if self.max_conjuncts is not None and not self.minimize_formula:
            raise ValueError(
                "max_conjuncts needs minimize_formula: true (the budget is kept by the minimisation)"
            )
        return self

    def tlinet_config(self, n_features: int, horizon: int) -> TLINetConfig:
        """The TLINet architecture for the system's sizes (``inference`` over the default structure)."""
        return self.inference.architecture(n_features, horizon, self.boolean_layers, where="inference")

    def policy_config(self) -> PolicyConfig:
        """The ``policy`` section (kept for callers of the dict-section era)."""
        return self.policy


class LearnedDynamicsConfig(ConfigModel):
    """Settings of the adversarial loop on a system with learned dynamics (stored in run.json).

    Attributes:
        rounds: rounds of (adversarial iterations, then a dynamics refit); the last round does
            not refit.
        iterations_per_round: adversarial iterations per round (None: the loop config's
            ``iterations``, filled in when the run starts).
        real_rollouts: real-simulator episodes of the current policy added after each round.
        dynamics_epochs: epochs of each dynamics fit.
        exploration_episodes: real episodes under uniformly random controls added to every fit.
        selection_episodes: demonstrations whose first states start the real-simulator
            selection of ``best/`` (0: keep the loop's own selection on the learned model).
    """

    rounds: int = Field(2, ge=1, le=MAX_ITERATIONS)
    iterations_per_round: int | None = Field(None, ge=1, le=MAX_ITERATIONS)
    real_rollouts: int = Field(100, ge=1, le=MAX_ROLLOUTS)
    dynamics_epochs: int = Field(30, ge=1, le=MAX_EPOCHS)
    exploration_episodes: int = Field(200, ge=0, le=MAX_ROLLOUTS)
    selection_episodes: int = Field(200, ge=0, le=MAX_ROLLOUTS)

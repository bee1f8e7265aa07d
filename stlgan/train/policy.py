"""Training a policy to satisfy formulas: maximise their robustness over differentiable rollouts.

Paper eq. (4): sample initial agent states from ``P0`` and environment trajectories from the data
(or the system's generator), roll the policy out through the known dynamics, and ascend the mean
smooth robustness of the objective with Adam, resampling the batch at every step.

The objective (:class:`~stlgan.nn.objective.Objective`) is a conjunction of frozen robustness
modules — a trained TLINet (:class:`~stlgan.nn.inference_model.InferenceModel`, possibly with
its own rules), compiled formulas (:class:`~stlgan.nn.compile.CompiledFormula`), or both
(``φ_θ ∧ φ_sl``). Three losses:

- ``"mean"`` (the paper's): ``−mean_j min_k r̃_k(y^j)``;
- ``"hinge"`` (default): ``Σ_k mean_j ReLU(margin − r̃_k(y^j))`` — a rollout that already
  satisfies every conjunct by ``margin`` stops pulling on the policy, so the batch's effort goes to
  the rollouts that still fail (the mean loss keeps over-optimising the easy ones and lets a few
  hard ones fail), and each conjunct gets its own gradient instead of only the current minimum.
- ``"expert"``: ``mean_k mean_j ReLU(τ_k − r̃_k(y^j)) / s_k`` with the targets and scales
  calibrated on the demonstrations (:func:`expert_targets`): ``τ_k = max(q_p(r̃_k(y^expert)), 0)``,
  the robustness the typical demonstration has on conjunct ``k`` (``p = expert_quantile``), and
  ``s_k`` its interquartile range there. A formula says *what* to satisfy; the demonstrations say
  *how well* the expert satisfies each part. Robustness alone is indifferent to that: a loose box
  ``G[18,50] (d_x < 0.085)`` is satisfied just as well by a fingertip that arrives late as by the
  expert's, and a policy maximising the minimum robustness sits in the middle of the box, not
  where the expert is. Pulled to the expert's own margins, each conjunct in units of its own
  spread, the policy does what the expert does within the formula (docs/training.md). The
  targets never go below 0, so a conjunct the demonstrations violate (an edited speed limit) is
  still required.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from stlgan.config import PolicyConfig
from stlgan.config.limits import check_policy_training
from stlgan.envs.base import System
from stlgan.envs.rollout import (
    Starts,
    policy_input_size,
    policy_inputs,
    random_rollout,
    rollout,
    sample_starts,
)
from stlgan.errors import ConfigError, SignalError
from stlgan.nn.objective import Objective
from stlgan.nn.optim import Adam
from stlgan.nn.policy import LSTMPolicy
from stlgan.progress import Progress, report


@dataclass(frozen=True)
class ExpertTargets:
    """The ``expert`` objective's calibration: per-conjunct targets ``τ`` and scales ``s``, ``[K]``."""

    targets: torch.Tensor
    scales: torch.Tensor


def expert_targets(
    objective: Objective, reference_features: np.ndarray, quantile: float = 0.5
) -> ExpertTargets:
    """Calibrate the ``expert`` objective on demonstrations' features ``[N, T+1, D]``.

    ``τ_k = max(q_quantile(r̃_k), 0)`` and ``s_k = max(IQR(r̃_k), 0.01·median|r̃_k|, 1e-6)`` over the
    demonstrations, where ``r̃_k`` is the objective's own (smooth) robustness of conjunct ``k``, so
    the targets are in the units the loss compares. The floor keeps a conjunct that every
    demonstration satisfies by the same amount (a constant signal) from dominating the loss.
    """
    features = torch.as_tensor(np.asarray(reference_features, dtype=np.float32))
    if features.ndim != 3 or features.shape[0] == 0:
        raise SignalError(
            f"expert targets need demonstrations' features [N, T+1, D], got shape {tuple(features.shape)}"
        )
    with torch.no_grad(), objective.frozen():
        robustness = objective(features).double()  # [K, N]
    probabilities = torch.tensor([0.25, float(quantile), 0.75], dtype=torch.float64)
    levels = torch.quantile(robustness, probabilities, dim=1)  # [3, K]
    floor = (0.01 * robustness.abs().median(dim=1).values).clamp_min(1e-6)
    scales = torch.maximum(levels[2] - levels[0], floor)
    return ExpertTargets(targets=levels[1].clamp_min(0.0).float(), scales=scales.float())


def policy_loss(
    robustness: torch.Tensor,
    objective: str,
    margin: float,
    weights: torch.Tensor | None = None,
    expert: ExpertTargets | None = None,
) -> torch.Tensor:
    """The loss to minimise from per-conjunct robustness ``[K, B]`` (see the module docstring).

    ``weights`` ``[K]`` scale the hinge and expert terms (default 1 each); the mean objective
    ignores them. ``expert`` (from :func:`expert_targets`) is required by the expert objective.
    """
    if objective == "mean":
        return -robustness.min(dim=0).values.mean()
    if objective == "expert":
        if expert is None:
            raise ConfigError("policy.objective expert needs targets calibrated on demonstrations")
        gaps = torch.relu(expert.targets.to(robustness)[:, None] - robustness)
        terms = (gaps / expert.scales.to(robustness)[:, None]).mean(dim=1)
        if weights is not None:
            terms = terms * weights.to(terms)
        return terms.mean()
    terms = torch.relu(margin - robustness).mean(dim=1)
    if weights is not None:
        terms = terms * weights.to(terms)
    return terms.sum()


def new_policy(
    system: System, config: PolicyConfig, rng: np.random.Generator, states: np.ndarray | None = None
) -> LSTMPolicy:
    """A fresh policy for ``system`` whose input scaling fits the policy inputs of ``states``
    ``[..., n_a + n_e]``.

    Without states, the scaling is fitted to random-policy rollouts of the system (they cover the
    reachable region roughly; the scaling only conditions the LSTM's inputs).
    """
    policy = LSTMPolicy(
        policy_input_size(system),
        system.control_low,
        system.control_high,
        hidden_size=config.hidden_size,
        num_layers=config.num_layers,
    )
    if states is None:
        starts = sample_starts(system, 256, rng)
        x_ag, _ = random_rollout(system, starts, rng)
        states = np.concatenate([x_ag, starts.env_traj], axis=-1)
    policy.set_normalisation(policy_inputs(system, states))
    return policy


def _control_effort(actions: torch.Tensor, system: System) -> torch.Tensor:
    """``mean_{j,t} Σ_i (u_i / ū_i)²`` with ``ū_i = max(|low_i|, |high_i|)`` (unit-free)."""
    scale = np.maximum(np.abs(system.control_low), np.abs(system.control_high))
    scale = torch.as_tensor(scale, dtype=actions.dtype, device=actions.device)
    return (actions / scale).square().sum(dim=-1).mean()


def _anchor_distance(
    anchor: LSTMPolicy, system: System, states: torch.Tensor, env: torch.Tensor, actions: torch.Tensor
) -> torch.Tensor:
    """``mean_{j,t} Σ_i ((u_i − u⁰_i) / ū_i)²``: the controls ``actions`` ``[B, T, m]`` of a rollout
    against those the ``anchor`` policy gives on the same states (``states`` ``[B, T+1, n_a]``,
    ``env`` ``[B, T+1, n_e]``), by teacher forcing; only ``actions`` carry a gradient."""
    with torch.no_grad():
        visited = system.policy_input(states[:, :-1].detach(), env[:, :-1].to(states.dtype))
        reference = anchor(visited.to(torch.float32)).to(actions.dtype)
    return _control_effort(actions - reference, system)


def _score(
    objective: Objective,
    system: System,
    policy: LSTMPolicy,
    starts: Starts,
    expert: ExpertTargets | None = None,
    control_weight: float = 0.0,
) -> tuple[float, ...]:
    """The validation key on fixed starts, higher is better.

    ``(share of rollouts satisfying every conjunct, mean min-robustness)``; with ``expert``
    targets, the expert objective's own loss (with its control term, negated) comes first, since
    satisfaction is not what that objective trades for.
    """
    with torch.no_grad():
        _, actions, feats = rollout(system, policy, starts.x_ag0, starts.env_traj)
        per_conjunct = objective(feats)
        rob = per_conjunct.min(dim=0).values
        key: tuple[float, ...] = (float((rob > 0).float().mean()), float(rob.mean()))
        if expert is not None:
            loss = policy_loss(per_conjunct, "expert", 0.0, expert=expert)
            loss = loss + control_weight * _control_effort(actions, system)
            key = (-float(loss), *key)
    return key


def train_policy(
    system: System,
    objective: Objective,
    *,
    config: PolicyConfig | None = None,
    policy: LSTMPolicy | None = None,
    seed: int = 0,
    env_pool: np.ndarray | None = None,
    normalisation_states: np.ndarray | None = None,
    reference_features: np.ndarray | None = None,
    progress: Progress | None = None,
    device: str = "cpu",
) -> tuple[LSTMPolicy, dict[str, Any]]:
    """Train (or continue training) a policy to maximise the objective's robustness.

    Args:
        system: the system (dynamics, features, samplers).
        objective: from :func:`build_objective`.
        config: training settings (default :class:`PolicyConfig`).
        policy: warm start (trained further, on a copy); None → a new policy.
        seed: seeds the batches and a new policy's weights (same seed → same result on the CPU).
        env_pool: environment trajectories ``[N, T+1, n_e]`` to resample from (the data's);
            None → the system's generator.
        normalisation_states: states ``[..., n]`` to fit a new policy's input scaling to.
        reference_features: the demonstrations' features ``[N, T+1, D]`` that calibrate the
            ``expert`` objective (required by it, unused by the others).
        progress: called after every step with ``(step, steps, metrics)``.
        device: ``"cpu"`` or ``"cuda"``.

    Raises:
        ConfigError: the rollouts of one step would need more memory than the machine has
            (estimated from the config and the system's sizes, before anything is allocated).

    Returns:
        ``(policy, metrics)``: the trained policy (on the CPU, in eval mode) and
        ``{"steps", "loss", "robustness_mean", "satisfaction", "best_step"}`` where ``satisfaction``
        is the share of validation rollouts with positive smooth robustness.
    """
    config = config or PolicyConfig()
    sizes = policy if policy is not None else config  # a warm start keeps its own sizes
    check_policy_training(
        max(config.batch_size, config.eval_size),
        int(system.horizon),
        policy_input_size(system),
        sizes.hidden_size,
        sizes.num_layers,
        len(system.control_low),
        "training the policy",
    )
    expert = None
    if config.objective == "expert":
        if reference_features is None:
            raise ConfigError(
                "policy.objective expert calibrates each conjunct on demonstrations: give a file "
                "with positives (--data DEMOS), or use objective hinge or mean"
            )
        expert = expert_targets(objective, reference_features, config.expert_quantile)
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    anchor = None
    if policy is None:
        policy = new_policy(system, config, rng, normalisation_states)
    else:
        policy = copy.deepcopy(policy)
        if config.anchor_weight:
            anchor = copy.deepcopy(policy).requires_grad_(False).eval()
    with objective.frozen():
        return _train(system, objective, config, policy, rng, env_pool, progress, device, expert, anchor)


def _train(
    system: System,
    objective: Objective,
    config: PolicyConfig,
    policy: LSTMPolicy,
    rng: np.random.Generator,
    env_pool: np.ndarray | None,
    progress: Progress | None,
    device: str,
    expert: ExpertTargets | None = None,
    anchor: LSTMPolicy | None = None,
) -> tuple[LSTMPolicy, dict[str, Any]]:
    """The optimisation loop of :func:`train_policy` (objective already frozen)."""
    policy.to(device).train()
    if anchor is not None:
        anchor.to(device)
    objective.to(device)
    optimiser = Adam(policy.parameters(), lr=config.lr)  # torch.optim.Adam's update, no start-up
    validation = sample_starts(system, config.eval_size, rng, env_pool)
    weights = objective.weights(config.rule_weight).to(device)
    best_key: tuple[float, ...] = (-math.inf,) * 3
    best_state, best_step = None, 0
    loss_value = float("nan")
    rob_mean = float("nan")
    for step in range(1, config.steps + 1):
        starts = sample_starts(system, config.batch_size, rng, env_pool)
        states, actions, feats = rollout(system, policy, starts.x_ag0, starts.env_traj)
        rob = objective(feats)
        loss = policy_loss(rob, config.objective, config.margin, weights, expert)
        if config.control_weight:
            loss = loss + config.control_weight * _control_effort(actions, system)
        if anchor is not None:
            env = torch.as_tensor(starts.env_traj, device=states.device)
            loss = loss + config.anchor_weight * _anchor_distance(anchor, system, states, env, actions)
        optimiser.zero_grad()
        loss.backward()
        if config.grad_clip > 0:
            nn.utils.clip_grad_norm_(policy.parameters(), config.grad_clip)
        optimiser.step()
        loss_value = float(loss.detach())
        rob_mean = float(rob.detach().min(dim=0).values.mean())
        if config.eval_every and (step % config.eval_every == 0 or step == config.steps):
            key = _score(objective, system, policy, validation, expert, config.control_weight)
            if key > best_key:
                best_key, best_step = key, step
                best_state = copy.deepcopy(policy.state_dict())
        report(progress, "policy", step, config.steps, {"loss": loss_value, "robustness": rob_mean})
    if best_state is not None:
        policy.load_state_dict(best_state)
    satisfaction, val_rob = _score(objective, system, policy, validation)
    policy.cpu().eval()
    objective.cpu()
    return policy, {
        "steps": config.steps,
        "loss": loss_value,
        "robustness_mean": val_rob,
        "satisfaction": satisfaction,
        "best_step": best_step if best_state is not None else config.steps,
    }

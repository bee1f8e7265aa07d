"""Training the inference model (TLINet ∧ rules) on positive and negative trajectories.

The loss is the paper's eq. (3)::

    L = mean_i ReLU(ε − l_i·r̃_i)  −  β1·ε  +  β2·R_bi  +  λ·R_2
    R_bi = mean over groups g of Σ_{θ ∈ g} θ(1 − θ)     (learned κ's per layer, p's per layer)
    R_2  = Σ_layers mean(p²)

with labels ``l ∈ {+1, −1}``, the smooth robustness ``r̃`` and the learned margin ``ε`` (kept ≥ 1e-5
by the projection). Training is Adam over shuffled mini-batches, seeded (``torch.Generator`` and a
numpy generator); every ``eval_every`` epochs the *decoded* formula is evaluated exactly (the hard
network, which equals the decoded formula's exact robustness) and the checkpoint with the fewest
misclassified training traces is kept (ties: larger margin, then later; the validation MCR is
reported to the progress callback). With a ``patience`` (early stopping), training stops once that
many epochs have passed since a checkpoint last improved the validation MCR or, at an equal
validation MCR, the training margin (without validation data: the training MCR, then the margin).
The kept network is then
rounded to readable thresholds, pruned greedily (:func:`stlgan.nn.decode.greedy_prune`) and scored
with the exact monitor.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from stlgan.config import TLINetTraining
from stlgan.config.limits import check_memory, tlinet_training_bytes
from stlgan.errors import SchemaError, StlganError
from stlgan.formula.ast import Formula
from stlgan.formula.semantics import robustness
from stlgan.nn.compile import CompiledFormula
from stlgan.nn.config import TLINetConfig, default_config
from stlgan.nn.decode import fit_conjuncts_, greedy_prune, misclassified, snap_thresholds_
from stlgan.nn.inference_model import InferenceModel
from stlgan.nn.optim import Adam
from stlgan.nn.tlinet import TLINet
from stlgan.progress import Progress, report

_EVAL_CHUNK = 256


def margin_loss(robustness: torch.Tensor, labels: torch.Tensor, epsilon: torch.Tensor) -> torch.Tensor:
    """``mean_i ReLU(ε − l_i·r̃_i)``: the hinge that asks every trace to be classified by margin ε."""
    return torch.relu(epsilon - labels * robustness).mean()


def bimodal_regulariser(groups: Sequence[torch.Tensor]) -> torch.Tensor:
    """``mean_g Σ_{θ ∈ g} θ(1−θ)``: pushes κ's and p's towards {0, 1} (0 when there are no groups)."""
    if not groups:
        return torch.zeros(())
    return torch.stack([(g * (1 - g)).sum() for g in groups]).mean()


def l2_regulariser(groups: Sequence[torch.Tensor]) -> torch.Tensor:
    """``Σ_g mean(p²)`` over the Boolean activation matrices."""
    return torch.stack([(g**2).mean() for g in groups]).sum()


def inference_loss(
    net: TLINet, robustness: torch.Tensor, labels: torch.Tensor, training: TLINetTraining | None = None
) -> tuple[torch.Tensor, dict[str, float]]:
    """The training loss of eq. (3) and its parts.

    Args:
        net: the network (holds ε, κ's and p's).
        robustness: smooth robustness ``[B]``.
        labels: ``[B]`` in {+1, −1}, same dtype as ``robustness``.
        training: the loss weights β1, β2, λ (default :class:`TLINetTraining`'s).

    Returns:
        ``(loss, metrics)`` with metrics ``loss, hinge, epsilon, bimodal, l2, accuracy`` (floats).
    """
    cfg = training or TLINetTraining()
    hinge = margin_loss(robustness, labels, net.epsilon)
    bimodal = bimodal_regulariser(net.bimodal_groups()).to(robustness)
    l2 = l2_regulariser(net.activation_groups()).to(robustness)
    loss = hinge - cfg.margin_weight * net.epsilon + cfg.bimodal_weight * bimodal + cfg.l2_weight * l2
    accuracy = (torch.where(robustness > 0, 1.0, -1.0) == labels).to(robustness.dtype).mean()
    metrics = {
        "loss": float(loss.detach()),
        "hinge": float(hinge.detach()),
        "epsilon": float(net.epsilon.detach()),
        "bimodal": float(bimodal.detach()),
        "l2": float(l2.detach()),
        "accuracy": float(accuracy),
    }
    return loss, metrics


@torch.no_grad()
def hard_robustness(model: InferenceModel, signals: torch.Tensor, *, pruned: bool = True) -> torch.Tensor:
    """Exact robustness ``[N]`` of the model's decoded formula, evaluated in chunks (bounded memory)."""
    saved = model.decode_masks
    if not pruned:
        model.decode_masks = None
    try:
        parts = [
            model(signals[i : i + _EVAL_CHUNK], hard=True) for i in range(0, signals.shape[0], _EVAL_CHUNK)
        ]
    finally:
        model.decode_masks = saved
    return torch.cat(parts) if parts else signals.new_zeros(0)


def classification_margin(robustness: torch.Tensor, labels: torch.Tensor) -> float:
    """``min_i l_i·r_i``: positive when every trace is classified correctly, by that much."""
    if robustness.numel() == 0:
        return float("nan")
    return float((labels * robustness).min())


def _as_features(array: Any, what: str) -> np.ndarray:
    data = np.asarray(array)
    if data.dtype.kind not in "fiu":
        raise SchemaError(f"{what}: expected a numeric array [N, T+1, D], got dtype {data.dtype}")
    if data.ndim != 3:
        raise SchemaError(f"{what}: expected an array of shape [N, T+1, D], got shape {list(data.shape)}")
    if not np.isfinite(data).all():
        n = int(np.argwhere(~np.isfinite(data))[0][0])
        raise SchemaError(f"{what}: trace {n} contains NaN or infinite values")
    return data.astype(np.float64)


def split_train_val(n: int, fraction: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A random split of ``range(n)``: ``round(fraction·n)`` indices for validation (at least one
    trace stays for training)."""
    order = rng.permutation(n)
    n_val = min(int(round(fraction * n)), max(n - 1, 0)) if fraction > 0 else 0
    return np.sort(order[n_val:]), np.sort(order[:n_val])


def train_inference(
    model_or_config: InferenceModel | TLINetConfig | None,
    positives_features: Any,
    negatives_features: Any,
    feature_names: Sequence[str],
    *,
    training: TLINetTraining | None = None,
    seed: int = 0,
    progress: Progress | None = None,
    rules: Sequence[Formula | CompiledFormula] = (),
    device: str | torch.device = "cpu",
    prune: bool = True,
    round_thresholds: bool = True,
    conjunct_coverage: float | None = None,
    tighten_conjuncts: bool = False,
) -> tuple[InferenceModel, dict[str, Any]]:
    """Train TLINet (∧ frozen rules) to separate positive from negative trajectories.

    Args:
        model_or_config: an :class:`InferenceModel` to continue training (warm start: its
            parameters, normalisation and rules are kept), a :class:`TLINetConfig` (the
            architecture) for a fresh model, or None for :func:`default_config` of the data.
        positives_features: ``[N+, T+1, D]`` features of the trajectories that satisfy the task.
        negatives_features: ``[N−, T+1, D]`` features of trajectories that do not.
        feature_names: the D names of the feature columns.
        training: how to train (epochs, batch size, learning rate, loss weights, checkpointing,
            validation split, early-stopping ``patience``, 0: train every epoch); default
            :class:`TLINetTraining`.
        seed: seeds the initialisation, the split and the batch order.
        progress: an ``"inference"`` event (epoch, epochs, the epoch's mean losses and the
            decoded MCRs) after each epoch.
        rules: formulas to conjoin with a fresh model (frozen); ignored for a warm start, which
            keeps the model's own rules.
        device: ``cpu`` or ``cuda``.
        prune: greedily prune the decoded formula on the training data.
        round_thresholds: round the kept network's thresholds to readable values
            (:func:`~stlgan.nn.decode.snap_thresholds_`) before pruning and scoring.
        conjunct_coverage: after pruning, loosen each conjunct of a conjunction-shaped network
            until it accepts this share of the training positives
            (:func:`~stlgan.nn.decode.fit_conjuncts_`); None leaves the thresholds as trained.
        tighten_conjuncts: with ``conjunct_coverage``, also tighten the conjuncts that accept more
            than that share, onto the positives' envelope (metrics ``loosened``, ``tightened``).

    Returns:
        ``(model, metrics)``: metrics holds ``train_mcr``, ``val_mcr`` (None without validation
        data), ``margin`` (``min l·r`` of the decoded formula on the training data, exact),
        ``epochs``, ``epochs_run`` (fewer when early stopping ended training), ``best_epoch``,
        ``epsilon``, ``n_train``, ``n_val`` and the final ``loss``.

    The model comes back on the CPU whatever ``device`` it was trained on.

    Raises:
        StlganError: no negatives (or no positives), or data that does not fit the model.
        ConfigError: the training would need more memory than the machine has (estimated from
            the architecture, the batch size and the data, before anything is allocated).
    """
    pos = _as_features(positives_features, "positives")
    neg = _as_features(negatives_features, "negatives")
    if neg.shape[0] == 0:
        raise StlganError(
            "TLINet needs negative trajectories (label -1) as well as positives: the data has none. "
            "Add undesired or random-policy trajectories (the adversarial loop supplies them)."
        )
    if pos.shape[0] == 0:
        raise StlganError("TLINet needs positive trajectories (label +1): the data has none")
    if pos.shape[1:] != neg.shape[1:]:
        raise SchemaError(
            f"positives have shape [N, {pos.shape[1]}, {pos.shape[2]}] but negatives "
            f"[N, {neg.shape[1]}, {neg.shape[2]}]"
        )
    horizon, n_features = pos.shape[1] - 1, pos.shape[2]
    if len(feature_names) != n_features:
        raise SchemaError(f"{len(feature_names)} feature names for {n_features} feature columns")

    model: InferenceModel
    warm = isinstance(model_or_config, InferenceModel)
    if isinstance(model_or_config, InferenceModel):
        model = model_or_config
        if model.feature_names != tuple(feature_names):
            raise StlganError(
                f"the model reads features {list(model.feature_names)}, the data has {list(feature_names)}"
            )
        config = model.config
    else:
        config = model_or_config if model_or_config is not None else default_config(n_features, horizon)
        if (config.n_features, config.horizon) != (n_features, horizon):
            raise StlganError(
                f"the config is for {config.n_features} features and horizon {config.horizon}; "
                f"the data has {n_features} features and horizon {horizon}"
            )
    if config.horizon != horizon:
        raise StlganError(f"the model has horizon {config.horizon}, the data {horizon}")
    training = training or TLINetTraining()
    epochs, batch_size, lr = training.epochs, training.batch_size, training.lr
    eval_every, val_split, patience = training.eval_every, training.val_split, training.patience
    _check_memory(config, training, pos.shape[0] + neg.shape[0])

    rng = np.random.default_rng(seed)
    generator = torch.Generator().manual_seed(seed)
    pos_train, pos_val = split_train_val(pos.shape[0], val_split, rng)
    neg_train, neg_val = split_train_val(neg.shape[0], val_split, rng)
    if not warm:
        model = InferenceModel(config, feature_names, rules, generator=generator)
    net = model.tlinet
    dtype = net.dtype
    device = torch.device(device)

    def stack(p_idx: np.ndarray, n_idx: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        x = np.concatenate([pos[p_idx], neg[n_idx]])
        y = np.concatenate([np.ones(len(p_idx)), -np.ones(len(n_idx))])
        return torch.as_tensor(x, dtype=dtype, device=device), torch.as_tensor(y, dtype=dtype, device=device)

    x_train, y_train = stack(pos_train, neg_train)
    x_val, y_val = stack(pos_val, neg_val)
    if not warm:
        net.fit_data(x_train.cpu(), generator, labels=y_train.cpu())
    model.to(device)
    model.decode_masks = None  # the parameters will change; any earlier pruning is stale

    optimiser = Adam(_parameter_groups(net, lr, training.type_lr_scale), lr=lr)  # torch's update, no start-up
    n_train = x_train.shape[0]
    best: tuple[tuple[int, float], int, dict[str, torch.Tensor]] | None = None
    last_metrics: dict[str, float] = {}
    # Early stopping: the best (−validation errors, margin) seen and the epoch it was reached.
    progress_key: tuple[int, float] | None = None
    improved_at = 0

    def checkpoint(epoch: int) -> None:
        nonlocal best, progress_key, improved_at
        model.eval()
        r = hard_robustness(model, x_train)
        errors = misclassified(r, y_train)
        margin = classification_margin(r, y_train)
        key = (-errors, margin if math.isfinite(margin) else -math.inf)
        if best is None or key >= best[0]:
            best = (key, epoch, copy.deepcopy(net.state_dict()))
        last_metrics["decoded_train_mcr"] = errors / max(n_train, 1)
        watched = key
        if x_val.shape[0]:  # selection uses the training data; early stopping watches validation
            val_errors = misclassified(hard_robustness(model, x_val), y_val)
            last_metrics["decoded_val_mcr"] = val_errors / x_val.shape[0]
            watched = (-val_errors, key[1])
        if progress_key is None or watched > progress_key:
            progress_key, improved_at = watched, epoch
        model.train()

    checkpoint(0)  # the initialisation competes too: training never returns something worse
    epochs_run = 0
    for epoch in range(1, epochs + 1):
        model.train()
        order = torch.randperm(n_train, generator=generator).to(device)
        sums: dict[str, float] = {}
        batches = 0
        for start in range(0, n_train, batch_size):
            index = order[start : start + batch_size]
            net.project_(generator)
            labels = y_train[index]
            learned, combined = model.network_and_model(x_train[index])
            # Positives are scored on the network alone, negatives on the conjunction: the network
            # must accept every positive (even one a frozen rule rejects, or a conjunction of
            # learned rules would accept ever fewer), but need not reject what the rules reject.
            r = torch.where(labels > 0, learned, combined)
            loss, stats = inference_loss(net, r, labels, training)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            for key, value in stats.items():
                sums[key] = sums.get(key, 0.0) + value
            batches += 1
        net.project_(generator)
        epochs_run = epoch
        last_metrics.update({key: value / batches for key, value in sums.items()})
        stop = False
        if epoch % eval_every == 0 or epoch == epochs:
            checkpoint(epoch)
            stop = patience > 0 and epoch - improved_at >= patience and epoch < epochs
        report(progress, "inference", epochs if stop else epoch, epochs, last_metrics)
        if stop:
            break

    if best is None:  # unreachable: the last epoch (or epochs == 0) always checkpoints
        raise RuntimeError("no checkpoint was evaluated")
    net.load_state_dict(best[2])
    model.eval()
    if round_thresholds:
        snap_thresholds_(net)
    if prune:
        model.decode_masks = greedy_prune(
            net, x_train, y_train, net.hard_masks(), extra=model.rule_robustness(x_train)
        )
    loosened = tightened = 0
    if conjunct_coverage is not None:
        loosened, tightened = fit_conjuncts_(
            net, x_train[y_train > 0], model.decode_masks, conjunct_coverage, tighten=tighten_conjuncts
        )
    metrics = evaluate_formula(model, x_train, y_train, x_val, y_val)
    metrics.update(
        loosened=loosened,
        tightened=tightened,
        epochs=epochs,
        epochs_run=epochs_run,
        best_epoch=best[1],
        epsilon=float(net.epsilon.detach()),
        loss=last_metrics.get("loss"),
        n_train=int(n_train),
        n_val=int(x_val.shape[0]),
    )
    model.meta = {**model.meta, "metrics": metrics}
    model.to("cpu")
    return model, metrics


def _check_memory(config: TLINetConfig, training: TLINetTraining, n_traces: int) -> None:
    """Refuse (ConfigError) a training that could never fit in memory, before building anything."""
    needed = tlinet_training_bytes(
        n_train=n_traces,
        batch=training.batch_size,
        length=config.horizon + 1,
        n_features=config.n_features,
        n_predicates=config.predicate_count,
        sliding=len(config.temporal) > 1,
        widths=[layer.width for layer in config.boolean],
        itemsize=8 if config.dtype == "float64" else 4,
    )
    check_memory(needed, "training TLINet", "lower n_predicates, the Boolean widths or batch_size")


def _parameter_groups(net: TLINet, lr: float, type_lr_scale: float) -> list[dict[str, Any]]:
    """Adam groups: the operator types κ learn at ``type_lr_scale · lr``, everything else at lr.

    A learned type flips the whole operator (∧ ↔ ∨, G ↔ F); at the full rate it oscillates between
    the two readings as positives and negatives take turns to violate the margin.
    """
    types = [layer.kappa for layer in [*net.temporal, *net.boolean] if layer.learned_type]
    ids = {id(t) for t in types}
    rest = [p for p in net.parameters() if p.requires_grad and id(p) not in ids]
    groups: list[dict[str, Any]] = [{"params": rest, "lr": lr}]
    if types:
        groups.append({"params": types, "lr": lr * type_lr_scale})
    return groups


def evaluate_formula(
    model: InferenceModel,
    x_train: torch.Tensor,
    y_train: torch.Tensor,
    x_val: torch.Tensor,
    y_val: torch.Tensor,
) -> dict[str, Any]:
    """Exact train/validation MCR and margin of the model's decoded formula (the exact monitor)."""
    formula = model.decode()

    def exact(x: torch.Tensor) -> torch.Tensor:
        if x.shape[0] == 0:
            return torch.zeros(0, dtype=torch.float64)
        values = robustness(formula, x.detach().cpu().numpy().astype(np.float64), model.feature_names)
        return torch.as_tensor(values, dtype=torch.float64)

    r_train, r_val = exact(x_train), exact(x_val)
    yt, yv = y_train.cpu().to(torch.float64), y_val.cpu().to(torch.float64)
    margin = classification_margin(r_train, yt)
    return {
        "train_mcr": misclassified(r_train, yt) / max(len(yt), 1),
        "val_mcr": misclassified(r_val, yv) / len(yv) if len(yv) else None,
        "margin": margin if math.isfinite(margin) else None,
    }

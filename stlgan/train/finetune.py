"""Fine-tuning: continue training a policy on a (learned or edited) formula in another system variant.

No new expert data is involved: initial states come from the new system's ``P0`` and environments
from its own generator (``navigation-ood``'s moved regions, or ``driving`` under a tightened speed
limit written into the formula), and the policy climbs the objective's robustness exactly as in
:func:`stlgan.train.policy.train_policy`, warm-started from the given policy.

:func:`run_finetune` is ``stlgan finetune``: it finds the policy (and the run's model) to start
from, trains, and writes the output folder through :class:`~stlgan.runs.RunFolder` (locked,
and never over the run it reads from).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from stlgan import runs
from stlgan.artifacts import atomic_write_text
from stlgan.envs.base import System
from stlgan.envs.rollout import load_policy_for  # re-exported: the one policy-for-system check
from stlgan.errors import ArtifactError, ConfigError
from stlgan.formula import Formula, parse, parse_file, to_string
from stlgan.formula.printer import file_text
from stlgan.nn.inference_model import InferenceModel
from stlgan.nn.objective import Objective, build_objective
from stlgan.nn.policy import LSTMPolicy, save_policy
from stlgan.progress import Progress
from stlgan.train.policy import PolicyConfig, train_policy

RUN_KIND = "finetune"


def finetune_policy(
    system: System,
    policy: LSTMPolicy,
    objective: Objective,
    *,
    config: PolicyConfig | None = None,
    reference_features: np.ndarray | None = None,
    seed: int = 0,
    progress: Progress | None = None,
    device: str = "cpu",
) -> tuple[LSTMPolicy, dict[str, Any]]:
    """Train a copy of ``policy`` further on ``objective`` in ``system`` (its own environments).

    The policy keeps its input scaling: the new variant's states are close enough to the old ones
    (the regions move, the speed limit drops) that re-fitting it would only throw away what the
    LSTM has learned to read.

    ``reference_features``: the (old) demonstrations' features that calibrate
    ``policy.objective: expert``; its targets never go below 0, so an edited conjunct the
    demonstrations violate is still required.

    Returns:
        ``(policy, metrics)`` as :func:`stlgan.train.policy.train_policy`.
    """
    return train_policy(
        system,
        objective,
        config=config,
        policy=policy,
        seed=seed,
        env_pool=None,
        reference_features=reference_features,
        progress=progress,
        device=device,
    )


def policy_meta(system: System, **extra: Any) -> dict[str, Any]:
    """A policy file's metadata: the system, its state and control names, and ``extra``."""
    return {
        "system": system.name,
        "state_names": list(system.state_names),
        "control_names": list(system.control_names),
        **extra,
    }


def objective_text(models: Sequence[InferenceModel], formulas: Sequence[Formula]) -> str:
    """The objective as one formula text: the models' decoded formulas, then ``formulas``, conjoined.

    One part is written alone; several are each parenthesised and joined by ``&``.
    """
    parts = [to_string(m.decode()) for m in models] + [to_string(f) for f in formulas]
    return " & ".join(f"({p})" for p in parts) if len(parts) > 1 else parts[0]


def run_objective_formula(run_dir: str | os.PathLike[str]) -> Any:
    """The formula a finetune folder's policy trained on, where it has no model; else None.

    A finetune folder without a ``model.pt`` was trained on its ``formula.stl`` alone, so
    fine-tuning it again continues on that formula. An adversarial run continues on its inference
    model (:func:`run_finetune`), not on ``best/formula.stl``: the minimised formula can keep
    absolute bounds that do not transfer (navigation-ood, seed 0: 9.8 % success after fine-tuning
    on the formula, 67.0 % on the model; docs/benchmarks.md).
    """
    folder = Path(run_dir)
    if not runs.is_run_dir(folder):
        return None
    info = runs.read_run(folder)
    if info.get("kind") == RUN_KIND and not (folder / "model.pt").is_file():
        path = folder / "formula.stl"
        if path.is_file():
            return parse_file(str(path))
    return None


def run_finetune(
    system: System,
    source: str | os.PathLike[str],
    output: str | os.PathLike[str],
    *,
    model_paths: Sequence[str | os.PathLike[str]] = (),
    formulas: Sequence[Formula] = (),
    rules: Sequence[Formula] = (),
    config: PolicyConfig | None = None,
    reference_features: np.ndarray | None = None,
    seed: int = 0,
    progress: Progress | None = None,
    device: str = "cpu",
) -> dict[str, Any]:
    """``stlgan finetune``: fine-tune the policy of ``source`` and write it to ``output``.

    Args:
        system: the system variant to train in.
        source: a policy file or a run (or finetune) folder, whose best policy starts.
        output: a ``.pt`` file (the policy alone) or a folder: ``policy.pt``, ``formula.stl`` (the
            objective), ``model.pt`` (and ``model_1.pt`` ...) for the models in the objective,
            then ``run.json``. A folder is locked while the command works in it, and refused when
            it is where the policy is read from, a run of another kind, or a folder with other files.
        model_paths: inference models (files or run folders) in the objective. Without them and
            without formulas, a run folder's own objective is its best model, or, for a finetune
            folder without one, the formula it trained on (:func:`run_objective_formula`).
        formulas, rules: formulas in the objective (``rules`` weigh ``policy.rule_weight``).
        config: policy-training settings.
        reference_features: the old demonstrations' positives, for ``policy.objective: expert``.
        seed, progress, device: as :func:`finetune_policy`.

    Returns:
        ``{"policy": the policy file written, "objective": the objective's text, **metrics}``.

    Raises:
        ConfigError: no objective.
        ArtifactError: a policy that does not fit ``system``, or an output that is refused.
    """
    policy, _, resolved = load_policy_for(source, system)
    paths = list(model_paths)
    formulas = list(formulas)
    if not paths and not formulas and Path(source).is_dir():
        # the run's learned objective (edited ones replace it): its inference model, or the
        # formula file a model-less finetune folder trained on
        trained_on = run_objective_formula(source)
        if trained_on is not None:
            formulas = [trained_on]
        else:
            paths = [runs.resolve_model_path(source)]
    if not paths and not formulas and not rules:
        raise ConfigError(
            "give the objective: --formula FILE or --add FORMULA (or a run folder with a model)"
        )
    models = [InferenceModel.load(runs.resolve_model_path(p)) for p in paths]
    objective = build_objective(system, models=models, formulas=formulas, rules=rules)
    text = objective_text(models, [*formulas, *rules])
    target = Path(output)
    if target.suffix == ".pt":
        if target.exists() and target.resolve() == resolved.resolve():
            raise ArtifactError(f"{target}: is the policy being fine-tuned; write to another file with -o")
        folder = None
    else:
        folder = runs.RunFolder.for_output(target, RUN_KIND, source=resolved)
    try:
        tuned, metrics = finetune_policy(
            system, policy, objective, config=config, reference_features=reference_features,
            seed=seed, progress=progress, device=device,
        )  # fmt: skip
        meta = policy_meta(system, objective=text, seed=seed, metrics=metrics, finetuned_from=str(resolved))
        written = target if folder is None else target / "policy.pt"
        with runs.writing(target, "nothing of the run it started from was changed"):
            save_policy(written, tuned, meta)
            if folder is not None:
                atomic_write_text(target / "formula.stl", file_text(parse(text)))  # as `fmt --check` expects
                for i, model in enumerate(models):
                    model.save(target / ("model.pt" if i == 0 else f"model_{i}.pt"), {"system": system.name})
                folder.write_info(
                    {"kind": RUN_KIND, "env": system.name, "seed": seed, "source": str(resolved),
                     "objective": text, "metrics": metrics}
                )  # fmt: skip
    finally:
        if folder is not None:
            folder.close()
    return {"policy": str(written), "objective": text, **metrics}

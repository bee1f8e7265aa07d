"""The training commands as library calls: what ``stlgan infer``, ``adversarial``,
``train-policy`` and ``train-bc`` do with their options.

The command line only parses and prints; finding the system, reading and checking the inputs,
deciding between the plain loop and the learned-dynamics method, refusing options that do not fit
the system or a resumed run, and writing the policy file happen here, where a Python caller gets
the same checks.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stlgan.artifacts import check_output_target
from stlgan.config import BCConfig, LearnedDynamicsConfig, PolicyConfig, TLINetSettings, load_config
from stlgan.config.defaults import DynamicsDefaults, command_config
from stlgan.data import Demonstrations, load_demonstrations
from stlgan.envs import get_system
from stlgan.envs.base import LearnedDynamicsSystem, System
from stlgan.envs.rollout import split_states
from stlgan.errors import ConfigError, SchemaError, UsageError
from stlgan.formula import Formula, parse, parse_file
from stlgan.input_guard import note_input
from stlgan.nn.inference_model import InferenceModel
from stlgan.nn.objective import build_objective
from stlgan.nn.policy import save_policy
from stlgan.progress import Progress
from stlgan.runs import resolve_model_path
from stlgan.train.adversarial import AdversarialConfig, load_adversarial_config, run_adversarial
from stlgan.train.bc import train_bc
from stlgan.train.finetune import objective_text, policy_meta
from stlgan.train.inference import train_inference
from stlgan.train.learned_dynamics import run_with_learned_dynamics
from stlgan.train.policy import train_policy


def resolve_system(env: str | None, demos_path: str | Path | None, option: str = "DEMOS") -> System:
    """The system ``env`` names, else the one the demonstrations file at ``demos_path`` records.

    Raises:
        UsageError: neither is given (``option`` names the command's demonstrations argument), or
            the file names no system.
        ConfigError: an unknown system name.
    """
    if env is not None:
        return get_system(env)
    if demos_path is None:
        raise UsageError(
            f"--env SYSTEM is required here (or {option}, a demonstrations file that names its system)"
        )
    recorded = load_demonstrations(demos_path).env
    if not recorded:
        raise UsageError(f"{demos_path}: the file names no system; pass --env SYSTEM (see `stlgan envs`)")
    return get_system(recorded)


def read_formula_files(paths: Sequence[str | Path] | None) -> list[Formula]:
    """The formulas of ``--formula`` files (each noted as an input, so no output replaces it)."""
    for path in paths or []:
        note_input(path)
    return [parse_file(str(path)) for path in paths or []]


def parse_rules(texts: Sequence[str] | None) -> list[Formula]:
    """The rules given as formula text with ``--add``."""
    return [parse(text, source="--add") for text in texts or []]


def load_model_file(path: str | Path) -> InferenceModel:
    """An inference model from a model file or a run folder's best (noted as an input)."""
    resolved = resolve_model_path(path)
    note_input(resolved)
    return InferenceModel.load(resolved)


def demonstrations_for(system: System, path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """``(env_pool, states, positive_features)`` of a demonstrations file of ``system``.

    The environment trajectories to sample from, the states to fit a new policy's input scaling
    to, and the positives' features that calibrate ``policy.objective: expert`` (None when the
    file has no positives).

    Raises:
        SchemaError: demonstrations with other features (or states) than ``system``'s.
    """
    demos = load_demonstrations(path)
    note_input(path)
    if tuple(demos.feature_names) != tuple(system.feature_names):
        raise SchemaError(
            f"{path}: the demonstrations' features are {list(demos.feature_names)}, the {system.name} "
            f"system's are {list(system.feature_names)}"
        )
    ag, env_pool = split_states(system, demos)
    positives = np.asarray(demos.positives().features, dtype=np.float64)
    return env_pool, np.concatenate([ag, env_pool], axis=-1), positives if positives.shape[0] else None


def policy_config(
    path: str | Path | None,
    overrides: Sequence[Any] = (),
    *,
    system: str | None = None,
    command: str = "train-policy",
) -> PolicyConfig:
    """PolicyConfig: ``system``'s defaults for ``command`` (``"train-policy"`` or ``"finetune"``;
    :mod:`stlgan.config.defaults`) < a YAML file of its keys (or of an adversarial config's
    ``policy:`` section) < the overrides."""
    return command_config(command, system, path, list(overrides), model=PolicyConfig, section="policy")


def bc_config(
    path: str | Path | None, overrides: Sequence[Any] = (), *, system: str | None = None
) -> BCConfig:
    """BCConfig: ``system``'s ``train-bc`` defaults < a YAML file of its keys < the overrides."""
    return command_config("train-bc", system, path, list(overrides), model=BCConfig)


def adversarial_config(
    path: str | Path | None,
    overrides: Sequence[Any] = (),
    *,
    resume: bool = False,
    system: str | None = None,
) -> AdversarialConfig | None:
    """The loop's config: ``system``'s defaults < the file < the overrides; None on ``resume``
    without a file (the run keeps its own; an ``("iterations", N)`` pair alone may extend it).

    Raises:
        ConfigError: a bad file or override, or ``KEY=VALUE`` overrides on resume.
    """
    if path is None and resume:
        if any(isinstance(s, str) for s in overrides):
            raise ConfigError("--set on --resume: the run keeps its config (--iterations extends it)")
        return None
    return load_adversarial_config(path, list(overrides), system=system)


def train_policy_file(
    system: System,
    output: str | Path,
    *,
    model_paths: Sequence[str | Path] = (),
    formula_paths: Sequence[str | Path] = (),
    rules: Sequence[str] = (),
    config: PolicyConfig | None = None,
    data_path: str | Path | None = None,
    seed: int = 0,
    device: str = "cpu",
    progress: Progress | None = None,
) -> dict[str, Any]:
    """``stlgan train-policy``: train a policy on the conjoined objective and write it to ``output``.

    Args:
        system: the system to train in.
        output: the policy file to write.
        model_paths: inference models (files or run folders) whose formulas are in the objective.
        formula_paths, rules: formula files and formula texts in the objective (rules weigh
            ``policy.rule_weight``).
        config: policy-training settings.
        data_path: demonstrations to sample environments from (and to fit the input scaling and
            calibrate ``policy.objective: expert`` to); None: the system's own generator.
        seed, device, progress: as :func:`~stlgan.train.policy.train_policy`.

    Returns:
        ``{"policy": output, "objective": the objective's text, **metrics}``.

    Raises:
        UsageError: no objective at all. ArtifactError, StlSyntaxError, SchemaError: bad inputs.
    """
    models = [load_model_file(path) for path in model_paths]
    formulas, added = read_formula_files(formula_paths), parse_rules(rules)
    if not models and not formulas and not added:
        raise UsageError("give at least one objective: --model MODEL, --formula FILE or --add FORMULA")
    objective = build_objective(system, models=models, formulas=formulas, rules=added)
    env_pool = states = reference = None
    if data_path is not None:
        env_pool, states, reference = demonstrations_for(system, data_path)
    policy, metrics = train_policy(
        system, objective, config=config, seed=seed, env_pool=env_pool, normalisation_states=states,
        reference_features=reference, progress=progress, device=device,
    )  # fmt: skip
    text = objective_text(models, [*formulas, *added])
    save_policy(output, policy, policy_meta(system, objective=text, seed=seed, metrics=metrics))
    return {"policy": str(output), "objective": text, **metrics}


def train_bc_file(
    system: System,
    demos_path: str | Path,
    output: str | Path,
    *,
    config: BCConfig | None = None,
    seed: int = 0,
    device: str = "cpu",
    progress: Progress | None = None,
) -> dict[str, Any]:
    """``stlgan train-bc``: clone the demonstrations' actions and write the policy to ``output``.

    ``output`` is checked before the training (a refused target costs no training time).

    Returns:
        ``{"policy": output, **metrics}`` (``train_mse``, ``val_mse`` ...).
    """
    demos: Demonstrations = load_demonstrations(demos_path)
    note_input(demos_path)
    check_output_target(output)
    policy, metrics = train_bc(system, demos, config=config, seed=seed, device=device, progress=progress)
    save_policy(output, policy, policy_meta(system, kind="bc", seed=seed, metrics=metrics))
    return {"policy": str(output), **metrics}


@dataclass(frozen=True)
class DynamicsOptions:
    """The learned-dynamics options of ``stlgan adversarial`` (None: not given, the defaults of
    :func:`~stlgan.train.learned_dynamics.run_with_learned_dynamics` apply).

    Attributes:
        refit_every: refit the model on the policy's real rollouts every K iterations (a
            divisor of the iterations; default: never, one round).
        real_rollouts, exploration_episodes, selection_episodes, dynamics_epochs: as in
            :class:`~stlgan.config.LearnedDynamicsConfig`.
    """

    refit_every: int | None = None
    real_rollouts: int | None = None
    exploration_episodes: int | None = None
    selection_episodes: int | None = None
    dynamics_epochs: int | None = None

    def given(self) -> list[str]:
        """The options given, as command-line flags (``--refit-every`` ...)."""
        return [
            "--" + f.name.replace("_", "-")
            for f in dataclasses.fields(self)
            if getattr(self, f.name) is not None
        ]

    def with_defaults(self, system: str) -> DynamicsOptions:
        """These options, with the ones not given taken from ``system``'s ``learned-dynamics``
        defaults (:mod:`stlgan.config.defaults`): a flag wins over the system's default."""
        base = command_config("learned-dynamics", system, None, model=DynamicsDefaults)
        given = {k: v for k, v in dataclasses.asdict(self).items() if v is not None}
        return DynamicsOptions(**{**base.to_dict(), **given})

    def settings(self) -> dict[str, int]:
        """The given options other than ``refit_every``, as keyword arguments."""
        return {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(self)
            if f.name != "refit_every" and getattr(self, f.name) is not None
        }


def has_learned_dynamics(system: System) -> bool:
    """Whether ``system`` rolls out through a learned model (the MuJoCo systems)."""
    return isinstance(system, LearnedDynamicsSystem)


def adversarial(
    system: System,
    demos_path: str | Path,
    run_dir: str | Path,
    *,
    config: AdversarialConfig | None = None,
    iterations: int | None = None,
    add: list[str] | None = None,
    seed: int = 0,
    resume: bool = False,
    dynamics: DynamicsOptions | None = None,
    device: str = "cpu",
    progress: Progress | None = None,
) -> dict[str, Any]:
    """``stlgan adversarial``: the loop, or on a MuJoCo system the whole learned-dynamics method.

    Args:
        system: the system.
        demos_path: the demonstrations file.
        run_dir: the run folder (new, or with ``resume`` the run to continue).
        config: the loop's config (None: the defaults, or on resume the run's).
        iterations: total iterations (overrides the config's; on resume it may extend a run of
            the plain loop).
        add: rules (formula text) conjoined to the config's.
        seed: the run's seed.
        resume: continue the run in ``run_dir``.
        dynamics: learned-dynamics options (only for systems with learned dynamics, and not on
            resume: a run keeps its own).
        device: ``"cpu"`` or ``"cuda"``.
        progress: receives the loop's progress events.

    Returns:
        :func:`~stlgan.train.adversarial.run_adversarial`'s result (with learned dynamics, also
        ``"dynamics"`` and ``"simulator_selection"``).

    Raises:
        ConfigError: options that do not fit the system or a resumed run.
    """
    dynamics = dynamics or DynamicsOptions()
    learned = has_learned_dynamics(system)
    given = dynamics.given()
    if given and not learned:
        raise ConfigError(
            f"{', '.join(given)}: only for systems with learned dynamics (mujoco-*), not {system.name}"
        )
    if given and resume:
        raise ConfigError(f"{', '.join(given)} on --resume: the run keeps its own settings")
    if learned and not resume:  # the system's shipped defaults fill the flags left out
        dynamics = dynamics.with_defaults(system.name)
    demos = load_demonstrations(demos_path)
    if config is None and not resume:  # the system's shipped defaults (stlgan.config.defaults)
        config = command_config("adversarial", system.name, None, model=AdversarialConfig)
    if add:
        if config is None:
            raise ConfigError("--add on --resume: the run's rules are fixed; start a new run to add rules")
        for text in add:
            parse(text, source="--add")  # refuse a bad formula before anything runs
        config = config.replace(rules=[*config.rules, *add])
    if config is not None and iterations is not None:
        config = config.replace(iterations=iterations)
    if not learned:
        return run_adversarial(
            system, demos, run_dir, config=config, seed=seed, resume=resume, iterations=iterations,
            data_path=str(demos_path), progress=progress, device=device,
        )  # fmt: skip
    if resume and iterations is not None:
        raise ConfigError("--iterations on --resume: a run with learned dynamics keeps its rounds")
    total = None if config is None else config.iterations
    per_round = dynamics.refit_every or total
    if total is not None and per_round is not None and (per_round < 1 or total % per_round):
        raise ConfigError(
            f"--refit-every {dynamics.refit_every}: must be a positive divisor of the {total} iterations"
        )
    settings = None  # on resume: the run's
    if total is not None and per_round is not None:
        settings = load_config(
            {"rounds": total // per_round, "iterations_per_round": per_round, **dynamics.settings()},
            LearnedDynamicsConfig,
            where="learned-dynamics options",
        )
    return run_with_learned_dynamics(
        system, demos, run_dir, config=config, settings=settings, seed=seed, resume=resume,
        data_path=str(demos_path), progress=progress, device=device,
    )  # fmt: skip


def infer_file(
    demos_path: str | Path,
    settings: TLINetSettings,
    *,
    config_path: str | Path | None = None,
    boolean_layers: int = 1,
    rule_files: Sequence[str | Path] = (),
    rules: Sequence[str] = (),
    output: str | Path | None = None,
    seed: int = 0,
    device: str = "cpu",
    progress: Progress | None = None,
) -> tuple[Formula, dict[str, Any]]:
    """``stlgan infer``: train TLINet on a demonstrations file and decode its formula.

    Args:
        demos_path: demonstrations with positives and negatives.
        settings: the TLINet settings (architecture and training; ``config_path`` is the file
            they came from, named in errors of the architecture).
        boolean_layers: 1 or 2 Boolean layers where the settings give none.
        rule_files, rules: frozen rules conjoined with the network (formula files, formula text).
        output: where to write the model (checked before the training); None: not written.
        seed, device, progress: as :func:`~stlgan.train.inference.train_inference`.

    Returns:
        ``(formula, metrics)``: the decoded formula and the training metrics.
    """
    data = load_demonstrations(demos_path)
    note_input(demos_path)  # `infer d.npz -o d.npz` is refused
    if output is not None:
        check_output_target(output)  # before the training, not after it
    where = str(config_path) if config_path is not None else None
    net_config = settings.architecture(len(data.feature_names), data.horizon, boolean_layers, where=where)
    frozen = [parse_file(str(path)) for path in rule_files] + [parse(t, source="--add") for t in rules]
    model, metrics = train_inference(
        net_config, data.positives().features, data.negatives().features, data.feature_names,
        training=settings.training(), seed=seed, rules=frozen, device=device, progress=progress,
    )  # fmt: skip
    model.to("cpu")
    formula = model.decode()
    if output is not None:
        model.save(output, {"metrics": metrics, "source": str(demos_path), "seed": seed})
    return formula, metrics

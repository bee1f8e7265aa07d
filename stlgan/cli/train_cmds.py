"""Commands: train-policy, adversarial, finetune, evaluate, train-bc and demo.

Each command parses its options, makes one library call and renders the result; heavy imports
(torch and the trainers) happen inside the functions so ``stlgan fmt`` and friends start fast.
"""

from __future__ import annotations

import contextlib
import json
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated, Any

import typer

from stlgan.artifacts import check_output_target, note_input
from stlgan.cli._options import (
    Device,
    DeviceOpt,
    EpochsOpt,
    SetOpt,
    StepsOpt,
    check_device,
    one_thread,
    overrides,
)
from stlgan.cli.app import app, fail
from stlgan.cli.app import progress_log as _progress_log  # a bar, or a line per tenth in pipes
from stlgan.errors import ConfigError

EnvOpt = Annotated[str, typer.Option("--env", metavar="SYSTEM", help="System name (see `stlgan envs`).")]
DemosEnvOpt = Annotated[
    str | None,
    typer.Option(
        "--env",
        metavar="SYSTEM",
        help="System name (see `stlgan envs`).",
        show_default="the system the demonstrations file names",
    ),
]
SeedOpt = Annotated[
    int, typer.Option("--seed", metavar="SEED", help="Random seed (same seed → same result on the CPU).")
]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print the result as one JSON object on stdout.")]
FormulaOpt = Annotated[
    list[Path] | None,
    typer.Option("--formula", metavar="FILE", help="Formula file to satisfy (repeatable; conjoined)."),
]
AddOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--add",
        metavar="FORMULA",
        help="A rule conjoined on the spot (repeatable): a requirement, weighted by policy.rule_weight "
        "(10 unless the config sets it) in the hinge against the learned or --formula conjuncts.",
    ),
]
ConfigOpt = Annotated[Path | None, typer.Option("-c", "--config", metavar="PATH", help="YAML config file.")]


# ---------------------------------------------------------------------------------------- helpers
def _note(message: str) -> None:
    print(message, file=sys.stderr)


def _system(name: str) -> Any:
    from stlgan.envs import get_system

    return get_system(name)


def _system_of(env: str | None, demos_path: Path | None, option: str = "DEMOS") -> Any:
    """The system ``--env`` names, else the one the demonstrations file records (its ``env``)."""
    if env is not None:
        return _system(env)
    if demos_path is None:
        raise fail(
            f"--env SYSTEM is required here (or {option}, a demonstrations file that names its system)"
        )
    from stlgan.data import load_demonstrations

    recorded = load_demonstrations(demos_path).env
    if not recorded:
        raise fail(f"{demos_path}: the file names no system; pass --env SYSTEM (see `stlgan envs`)")
    return _system(recorded)


def _formula_files(paths: list[Path] | None) -> list[Any]:
    """The formulas of ``--formula`` files."""
    from stlgan.formula import parse_file

    for path in paths or []:
        note_input(path)  # an -o naming this file is refused
    return [parse_file(str(p)) for p in paths or []]


def _added_rules(adds: list[str] | None) -> list[Any]:
    """The rules given as text with ``--add``."""
    from stlgan.formula import parse

    return [parse(text, source="--add") for text in adds or []]


def _load_policy_for(path: Path, system: Any) -> tuple[Any, dict[str, Any], Path]:
    """A policy file (or a run folder's best policy) that fits ``system`` (one library check)."""
    from stlgan.train.rollout import load_policy_for

    policy, meta, resolved = load_policy_for(path, system)
    note_input(resolved)  # an -o naming it is refused
    return policy, meta, resolved


def _demonstrations_for(system: Any, path: Path) -> tuple[Any, Any, Any]:
    """``(env_pool, states, positive_features)`` of a demonstrations file of ``system``.

    The environment trajectories to sample from, the states to fit a new policy's input scaling
    to, and the positives' features that calibrate ``policy.objective: expert``.
    """
    import numpy as np

    from stlgan.data import load_demonstrations
    from stlgan.errors import SchemaError
    from stlgan.train.rollout import split_states

    demos = load_demonstrations(path)
    note_input(path)  # an -o naming this file is refused
    if tuple(demos.feature_names) != tuple(system.feature_names):
        raise SchemaError(
            f"{path}: the demonstrations' features are {list(demos.feature_names)}, the {system.name} "
            f"system's are {list(system.feature_names)}"
        )
    ag, env_pool = split_states(system, demos)
    positives = np.asarray(demos.positives().features, dtype=np.float64)
    return env_pool, np.concatenate([ag, env_pool], axis=-1), positives if positives.shape[0] else None


def _load_model(path: Path) -> Any:
    from stlgan.nn.inference_model import InferenceModel
    from stlgan.runs import resolve_model_path

    resolved = resolve_model_path(path)
    note_input(resolved)  # an -o naming it is refused
    return InferenceModel.load(resolved)


def _policy_meta(system: Any, **extra: Any) -> dict[str, Any]:
    from stlgan.train.finetune import policy_meta

    return policy_meta(system, **extra)


def _policy_config(path: Path | None, settings: list[Any]) -> Any:
    """PolicyConfig from a YAML file of its keys (or of an adversarial config's ``policy:`` section)."""
    from stlgan.config import PolicyConfig, load_config

    return load_config(path, PolicyConfig, settings, section="policy")


def _print_json(obj: Any) -> None:
    print(json.dumps(obj, sort_keys=True))


def _policy_progress(update: Any) -> Any:
    return lambda done, total, m: update(done, total, f"robustness {m.get('robustness', float('nan')):+.3f}")


def _objective_text(models: list[Any], formulas: list[Any]) -> str:
    from stlgan.formula import to_string

    parts = [to_string(m.decode()) for m in models] + [to_string(f) for f in formulas]
    return " & ".join(f"({p})" for p in parts) if len(parts) > 1 else parts[0]


# ----------------------------------------------------------------------------------- train-policy
@app.command("train-policy")
def train_policy_cmd(
    env: DemosEnvOpt = None,
    model: Annotated[
        list[Path] | None,
        typer.Option("--model", metavar="MODEL", help="Inference model file or run folder (repeatable)."),
    ] = None,
    formula: FormulaOpt = None,
    add: AddOpt = None,
    config: ConfigOpt = None,
    data: Annotated[
        Path | None,
        typer.Option(
            "--data",
            metavar="DEMOS",
            help="Demonstrations to sample environments from.",
            show_default="the system's own generator",
        ),
    ] = None,
    output: Annotated[
        Path, typer.Option("-o", "--output", metavar="PATH", help="Policy file to write.")
    ] = Path("policy.pt"),
    set_: SetOpt = None,
    steps: StepsOpt = None,
    seed: SeedOpt = 0,
    device: DeviceOpt = Device.cpu,
    as_json: JsonOpt = False,
) -> None:
    """Train a policy that maximises the robustness of models and formulas (conjoined)."""
    from stlgan.nn.policy import save_policy
    from stlgan.train.policy import build_objective, train_policy

    system = _system_of(env, data, "--data DEMOS")
    target = check_device(device)
    cfg = _policy_config(config, overrides(set_, steps=steps))
    models = [_load_model(p) for p in model or []]
    formulas, rules = _formula_files(formula), _added_rules(add)
    if not models and not formulas and not rules:
        raise fail("give at least one objective: --model MODEL, --formula FILE or --add FORMULA")
    objective = build_objective(system, models=models, formulas=formulas, rules=rules)
    env_pool = states = reference = None
    if data is not None:
        env_pool, states, reference = _demonstrations_for(system, data)
    with _progress_log("training policy") as update:
        policy, metrics = train_policy(
            system,
            objective,
            config=cfg,
            seed=seed,
            env_pool=env_pool,
            normalisation_states=states,
            reference_features=reference,
            progress=_policy_progress(update),
            device=target,
        )
    text = _objective_text(models, [*formulas, *rules])
    save_policy(output, policy, _policy_meta(system, objective=text, seed=seed, metrics=metrics))
    if as_json:
        _print_json({"policy": str(output), "objective": text, **metrics})
    else:
        _note(
            f"wrote {output}: satisfaction {metrics['satisfaction']:.1%}, "
            f"robustness {metrics['robustness_mean']:+.3f}"
        )


# ------------------------------------------------------------------------------------ adversarial
DemosArg = Annotated[Path, typer.Argument(metavar="DEMOS", help="Demonstrations file (.npz).")]
RunDirOpt = Annotated[Path, typer.Option("-o", "--output", metavar="PATH", help="Run folder to write.")]
IterationsOpt = Annotated[
    int | None,
    typer.Option(
        "--iterations",
        metavar="N",
        help="Number of iterations (same as --set iterations=N).",
        show_default="the config's",
    ),
]
ResumeOpt = Annotated[bool, typer.Option("--resume", help="Continue the run in the folder.")]
RefitEveryOpt = Annotated[
    int | None,
    typer.Option(
        "--refit-every",
        metavar="N",
        help="Learned dynamics: refit the model on the policy's real rollouts every N iterations.",
        show_default="never",
    ),
]
RealRolloutsOpt = Annotated[
    int | None,
    typer.Option(
        "--real-rollouts", metavar="N", help="Learned dynamics: real episodes per refit.", show_default="100"
    ),
]
ExplorationOpt = Annotated[
    int | None,
    typer.Option(
        "--exploration-episodes",
        metavar="N",
        help="Learned dynamics: random-control episodes in every fit.",
        show_default="200",
    ),
]
SelectionEpisodesOpt = Annotated[
    int | None,
    typer.Option(
        "--selection-episodes",
        metavar="N",
        help="Learned dynamics: choose best/ by real-simulator DTW from N demonstrations' "
        "first states (0: on the learned model).",
        show_default="200",
    ),
]
DynamicsEpochsOpt = Annotated[
    int | None,
    typer.Option(
        "--dynamics-epochs", metavar="N", help="Learned dynamics: epochs of each fit.", show_default="30"
    ),
]


@app.command("adversarial")
def adversarial_cmd(
    demos_path: DemosArg, output: RunDirOpt, env: DemosEnvOpt = None, config: ConfigOpt = None,
    set_: SetOpt = None,
    iterations: IterationsOpt = None, add: AddOpt = None, seed: SeedOpt = 0, resume: ResumeOpt = False,
    refit_every: RefitEveryOpt = None, real_rollouts: RealRolloutsOpt = None,
    exploration_episodes: ExplorationOpt = None, selection_episodes: SelectionEpisodesOpt = None,
    dynamics_epochs: DynamicsEpochsOpt = None, device: DeviceOpt = Device.cpu, as_json: JsonOpt = False,
) -> None:  # fmt: skip
    """The generative adversarial loop: infer a formula, train a policy, repeat; best/ holds one iteration.

    On a system with learned dynamics (mujoco-*) it is the whole method: the model is fitted on
    the demonstrations and random-control episodes, refitted on the policy's real rollouts every
    --refit-every iterations, and best/ is chosen in the real simulator.
    """
    from stlgan.train.commands import DynamicsOptions, adversarial

    system, target = _system_of(env, demos_path), check_device(device)
    cfg = _adversarial_config(config, overrides(set_, iterations=iterations), resume)
    options = DynamicsOptions(
        refit_every, real_rollouts, exploration_episodes, selection_episodes, dynamics_epochs
    )
    with _loop_display() as progress:
        result = adversarial(
            system, demos_path, output, config=cfg, iterations=iterations, add=add, seed=seed,
            resume=resume, dynamics=options, device=target, progress=progress,
        )  # fmt: skip
    _print_run(output, result, as_json)


def _adversarial_config(path: Path | None, settings: list[Any], resume: bool) -> Any:
    """The loop's config: the file (or the defaults) with the overrides; None on ``--resume``
    without ``-c`` (the run keeps its own; ``--iterations`` alone may extend it)."""
    from stlgan.train.adversarial import load_adversarial_config

    if path is None and resume:
        if any(isinstance(s, str) for s in settings):
            raise ConfigError("--set on --resume: the run keeps its config (--iterations extends it)")
        return None
    return load_adversarial_config(path, settings)


def _print_run(output: Path, result: dict[str, Any], as_json: bool) -> None:
    """The adversarial result: JSON on stdout, or the summary on stderr and the formula on stdout."""
    if as_json:
        _print_json(result)
        return
    if result["best_restored"]:
        _note(f"note: best/ was damaged ({result['best_restored']}); restored from its iteration")
    _note(_run_summary(output, result))
    if result["best"] is not None:
        print(result["best"]["formula"])


#: what each selection means, for the last log line
SELECTED_BY = {
    "last": "the last iteration (selection: last, the default; not chosen by score)",
    "dtw": "the iteration with the highest dtw score (selection: dtw)",
    "simulator": "the iteration closest to the demonstrations in the real simulator (learned dynamics)",
}
#: printed once, before the first iteration's line
LOOP_LEGEND = (
    "dtw score: minus the DTW distance from the policy's rollouts to the demonstrations "
    "(higher is closer, 0 is identical) | success: share of those rollouts satisfying the system's "
    "true formula | mcr: TLINet's misclassification rate on its training sample (rising as the "
    "policy's rollouts look more like the expert's: the loop working)"
)
#: progress labels of the learned-dynamics phases
DRIVER_PHASES = {"dynamics": "fitting the dynamics", "selection": "choosing best/ in the simulator"}
#: where each phase of an iteration starts, and its share of the iteration, for the bar's ETA
PHASE_SPAN = {"negatives": (0.0, 0.0), "inference": (0.0, 0.4), "policy": (0.4, 0.55), "score": (0.95, 0.05)}


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def _iteration_label(k: int, n: int) -> str:
    """Iteration ``k`` as the run folder numbers it (``iter_000`` is 0), and its place in the run."""
    return f"iteration {k} ({k + 1} of {n})"


def _run_summary(output: Path, result: dict[str, Any]) -> str:
    text = f"run folder {output}: {_plural(result['iterations'], 'iteration')}"
    if result["best_iteration"] is None:
        return text
    why = SELECTED_BY.get(result.get("selected_by", ""), "the selected iteration")
    return f"{text}; best/ holds iteration {result['best_iteration']}, {why}"


def _iteration_line(record: Any, n: int) -> str:
    return (
        f"{_iteration_label(record.iteration, n)}: dtw score {record.dtw_score:.1f}"
        + (f", success {record.success_rate:.1%}" if record.success_rate is not None else "")
        + (f", mcr {record.train_mcr:.3f}" if record.train_mcr is not None else "")
        + f" ({record.seconds:.0f} s)"
    )


class _LoopPrinter:
    """The loop's events as log lines (``log``) and, on a terminal, a bar over the whole run (``update``)."""

    def __init__(self, log: Any, update: Any) -> None:
        self.log, self.update, self.legend_shown = log, update, False

    def __call__(self, event: Any) -> None:
        n, k = event.iterations or 1, event.iteration or 0
        if event.phase == "done":
            if not self.legend_shown:
                self.log(LOOP_LEGEND)
                self.legend_shown = True
            self.log(_iteration_line(event.record, n))
        elif event.phase in DRIVER_PHASES:
            self.log(DRIVER_PHASES[event.phase])
        if self.update is None:
            return
        label = DRIVER_PHASES.get(event.phase, f"{_iteration_label(k, n)}: {event.phase}")
        start, share = PHASE_SPAN.get(event.phase, (1.0, 0.0))
        fraction = event.done / event.total if event.total else 0.0
        info = f"{event.done}/{event.total}" if event.phase in ("inference", "policy") else ""
        self.update(completed=k + start + share * fraction, total=n, description=label, info=info)


@contextlib.contextmanager
def _loop_display() -> Iterator[Any]:
    """The loop's progress on stderr: a line per finished iteration and per learned-dynamics phase.

    On a terminal, a bar over the whole run with its ETA sits below those lines (they are printed
    above it, so they stay when it goes); in pipes and files, only the lines.
    """
    if not sys.stderr.isatty():
        yield _LoopPrinter(_note, None)
        return
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.percentage:>3.0f}%"),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        TextColumn("{task.fields[info]}"),
        console=Console(stderr=True),
        transient=True,
    ) as bar:
        task = bar.add_task("adversarial", total=None, info="")

        def log(text: str) -> None:  # above the bar, taken literally (no rich markup)
            bar.console.print(text, markup=False, highlight=False)

        yield _LoopPrinter(log, lambda **fields: bar.update(task, **fields))


def _run_loop(system, demos, output, cfg, seed, resume, iterations, data_path, device) -> dict[str, Any]:
    from stlgan.train.adversarial import run_adversarial

    with _loop_display() as progress:
        return run_adversarial(
            system, demos, output, config=cfg, seed=seed, resume=resume, iterations=iterations,
            data_path=data_path, progress=progress, device=device,
        )  # fmt: skip


# --------------------------------------------------------------------------------------- finetune
SourceArg = Annotated[Path, typer.Argument(metavar="RUN_DIR|POLICY", help="Run folder or policy file.")]
FinetuneModelOpt = Annotated[
    list[Path] | None,
    typer.Option(
        "--model",
        metavar="MODEL",
        help="Inference model file or run folder (repeatable).",
        show_default="the run folder's best model",
    ),
]
CalibrationOpt = Annotated[
    Path | None,
    typer.Option(
        "--data",
        metavar="DEMOS",
        help="Demonstrations that calibrate policy.objective expert (its positives).",
    ),
]
FinetuneOutputOpt = Annotated[
    Path, typer.Option("-o", "--output", metavar="PATH", help="Output folder (or a .pt policy file).")
]


@app.command("finetune")
def finetune_cmd(
    source: SourceArg, env: EnvOpt, formula: FormulaOpt = None, add: AddOpt = None,
    model: FinetuneModelOpt = None, config: ConfigOpt = None, data: CalibrationOpt = None,
    output: FinetuneOutputOpt = Path("finetuned"), set_: SetOpt = None, steps: StepsOpt = None,
    seed: SeedOpt = 0, device: DeviceOpt = Device.cpu, as_json: JsonOpt = False,
) -> None:  # fmt: skip
    """Continue training a policy on the learned (or edited) formula in another system variant."""
    from stlgan.train.finetune import run_finetune

    system, target = _system(env), check_device(device)
    cfg = _policy_config(config, overrides(set_, steps=steps))
    reference = None if data is None else _demonstrations_for(system, data)[2]
    with _progress_log("fine-tuning policy") as update:
        result = run_finetune(
            system, source, output, model_paths=list(model or []), formulas=_formula_files(formula),
            rules=_added_rules(add), config=cfg, reference_features=reference,
            seed=seed, progress=_policy_progress(update), device=target,
        )  # fmt: skip
    if as_json:
        return _print_json(result)
    _note(f"wrote {result['policy']}: satisfaction {result['satisfaction']:.1%}, "
          f"robustness {result['robustness_mean']:+.3f}")  # fmt: skip


# --------------------------------------------------------------------------------------- evaluate
@app.command("evaluate")
def evaluate_cmd(
    policy_path: Annotated[Path, typer.Argument(metavar="POLICY", help="Policy file or run folder.")],
    env: EnvOpt,
    formula: Annotated[
        Path | None,
        typer.Option(
            "--formula",
            metavar="FILE",
            help="Formula file to judge by.",
            show_default="the system's ground truth, else the run's own formula",
        ),
    ] = None,
    n: Annotated[int, typer.Option("-n", metavar="N", help="Number of episodes.")] = 1000,
    seed: SeedOpt = 0,
    as_json: JsonOpt = False,
) -> None:
    """Roll a policy out on fresh episodes: success rate and robustness against a formula.

    The formula is --formula, else the system's ground truth. The MuJoCo systems have none: they
    report the environment's reward, and the satisfaction of the run's own learned formula (the
    formula.stl beside the policy, or the policy's training objective) when there is one.
    """
    from stlgan.evaluate import evaluate_policy, ground_truth, policy_formula

    system = _system(env)
    one_thread()
    policy, meta, resolved = _load_policy_for(policy_path, system)
    judged = _formula_files([formula])[0] if formula is not None else None
    source: str | None = str(formula) if formula is not None else "ground truth"
    if judged is None and ground_truth(system) is None and hasattr(system, "evaluate_in_simulator"):
        found = policy_formula(resolved, meta)
        judged, source = found if found is not None else (None, None)
    result = evaluate_policy(system, policy, judged, n=n, seed=seed)
    result["formula_source"] = source if result.get("formula") is not None else None
    if as_json:
        if result.get("formula") is not None:
            from stlgan.formula.parser import parse
            from stlgan.formula.size import formula_size

            result["size"] = formula_size(parse(result["formula"])).as_dict()
        _print_json(result)
        return
    if result["formula"] is None:
        print("formula: none (the system has no ground truth and the policy no formula.stl; see --formula)")
    else:
        print(f"formula: {result['formula']}  ({source})")
        print(_summary_line("all", result))
    if "reward_mean" in result:  # simulator systems (MuJoCo): the environment's own reward
        print(
            f"{'reward':>10}: {result['reward_mean']:.2f} ± {result['reward_std']:.2f} per episode "
            f"(n = {result['n']})"
        )
    for name, summary in result.get("situations", {}).items():
        print(_summary_line(name, summary))


def _summary_line(name: str, s: dict[str, Any]) -> str:
    return (
        f"{name:>10}: success {s['success_rate']:.1%}  robustness {s['robustness_mean']:+.3f} "
        f"± {s['robustness_std']:.3f}  (n = {s['n']})"
    )


# --------------------------------------------------------------------------------------- train-bc
@app.command("train-bc")
def train_bc_cmd(
    demos_path: Annotated[
        Path, typer.Argument(metavar="DEMOS", help="Demonstrations file (.npz) with actions.")
    ],
    env: DemosEnvOpt = None,
    output: Annotated[
        Path, typer.Option("-o", "--output", metavar="PATH", help="Policy file to write.")
    ] = Path("bc.pt"),
    config: ConfigOpt = None,
    set_: SetOpt = None,
    epochs: EpochsOpt = None,
    seed: SeedOpt = 0,
    device: DeviceOpt = Device.cpu,
    as_json: JsonOpt = False,
) -> None:
    """Behavioural cloning baseline: the same LSTM, supervised on the demonstrations' actions."""
    from stlgan.config import BCConfig, load_config
    from stlgan.data import load_demonstrations
    from stlgan.nn.policy import save_policy
    from stlgan.train.bc import train_bc

    system = _system_of(env, demos_path)
    target = check_device(device)
    cfg = load_config(config, BCConfig, overrides(set_, epochs=epochs))
    demos = load_demonstrations(demos_path)
    note_input(demos_path)  # an -o naming this file is refused
    check_output_target(output)  # before the training, not after it
    with _progress_log("behavioural cloning") as update:
        policy, metrics = train_bc(
            system,
            demos,
            config=cfg,
            seed=seed,
            device=target,
            progress=lambda done, total, m: update(done, total, f"mse {m['train_mse']:.4f}"),
        )
    save_policy(output, policy, _policy_meta(system, kind="bc", seed=seed, metrics=metrics))
    if as_json:
        _print_json({"policy": str(output), **metrics})
    else:
        _note(
            f"wrote {output}: train mse {metrics['train_mse']:.4f}, validation mse {metrics['val_mse']:.4f}"
        )


# ------------------------------------------------------------------------------------------- demo
#: The demo's quick settings (≤ 10 minutes on 2 cores) and the paper's sizes (``--full``).
#: The counterexample-guided loop (docs/training.md), as in examples/configs/adversarial_navigation.yaml.
_DEMO_LOOP: dict[str, Any] = {
    "accumulate_formulas": True,
    "conjunct_coverage": 0.98,
    "selection": "last",
    "policy_objective": "formula",
}
_DEMO_TLINET: dict[str, Any] = {"n_predicates": 20, "boolean": [{"width": 1, "type": "and"}]}
DEMO_QUICK: dict[str, Any] = {
    "demos": 300,
    "config": {
        **_DEMO_LOOP,
        "iterations": 6,
        "inference": {**_DEMO_TLINET, "epochs": 60},
        "policy": {"steps": 200, "batch_size": 64},
    },
}
#: Episodes the demo's figure draws (a 2 × 3 grid).
DEMO_FIGURE_EPISODES = 6
#: Fresh episodes the demo evaluates the learned policy and the expert on.
DEMO_EVAL_EPISODES = (500, 200)
DEMO_FULL: dict[str, Any] = {
    "demos": 1000,
    "config": {
        **_DEMO_LOOP,
        "iterations": 10,
        "inference": {**_DEMO_TLINET, "epochs": 100},
        "policy": {"steps": 300, "batch_size": 64},
    },
}


@app.command("demo")
def demo_cmd(
    output: Annotated[
        Path, typer.Option("-o", "--output", metavar="PATH", help="Folder for the data, run and figure.")
    ] = Path("stlgan-demo"),
    full: Annotated[
        bool,
        typer.Option("--full", help="The paper's sizes: 1000 demonstrations, 10 iterations (much longer)."),
    ] = False,
    set_: SetOpt = None,
    seed: SeedOpt = 0,
    as_json: JsonOpt = False,
) -> None:
    """Navigation end to end: expert data → adversarial training → learned formula, success rates, figure."""
    import time

    import numpy as np
    import torch

    from stlgan.config import AdversarialConfig, load_config
    from stlgan.data import save_demonstrations
    from stlgan.evaluate import evaluate_features, evaluate_policy
    from stlgan.formula import to_string
    from stlgan.nn.policy import load_policy
    from stlgan.runs import resolve_policy_path
    from stlgan.train.rollout import rollout, split_states

    one_thread()
    settings = DEMO_FULL if full else DEMO_QUICK
    cfg = load_config(settings["config"], AdversarialConfig, overrides(set_), where="the demo's settings")
    run_dir = output / "run"
    if run_dir.exists() and any(run_dir.iterdir()):
        raise fail(f"{run_dir}: already exists and is not empty; pick another -o folder")
    started = time.perf_counter()
    system = _system("navigation")
    n_demos = int(settings["demos"])
    _note(f"[1/4] generating {n_demos} expert demonstrations of navigation")
    with _progress_log("expert demonstrations") as update:
        demos = system.expert(n_demos, np.random.default_rng(seed), progress=lambda d, t: update(d, t))
    demos_path = output / "demos.npz"
    save_demonstrations(demos_path, demos)
    _note(f"[2/4] adversarial training, {cfg.iterations} iterations → {run_dir}")
    result = _run_loop(system, demos, run_dir, cfg, seed, False, None, str(demos_path), "cpu")
    _note("[3/4] evaluating the learned policy and the expert on fresh episodes")
    policy, _ = load_policy(resolve_policy_path(run_dir))
    n_ours, n_expert = DEMO_EVAL_EPISODES
    ours = evaluate_policy(system, policy, n=n_ours, seed=seed + 1)
    expert_demos = system.expert(n_expert, np.random.default_rng(seed + 2))
    expert = evaluate_features(
        system, system.true_formula, np.asarray(expert_demos.features, dtype=np.float64)
    )
    from stlgan.formula import parse_file

    learned = parse_file(str(run_dir / "best" / "formula.stl"))
    _note("[4/4] drawing the figure")
    x_ag, x_env = split_states(system, demos)
    with torch.no_grad():
        policy_states = rollout(system, policy, x_ag[:, 0], x_env)[0].double().numpy()
    figure = output / "navigation.png"
    from stlgan.plots import plot_demonstrations

    plot_demonstrations(
        demos,
        system,
        figure,
        n=DEMO_FIGURE_EPISODES,
        policy_states=policy_states,
        title=(
            f"navigation: expert vs learned policy ({n_demos} demonstrations, "
            f"{cfg.iterations} iteration{'s' if cfg.iterations != 1 else ''}, seed {seed})"
        ),
        summary=(
            f"success against the true formula: learned policy {ours['success_rate']:.1%} "
            f"({n_ours} fresh episodes), expert {expert['success_rate']:.1%} ({n_expert})"
        ),
        formula=learned,
        formula_label=f"learned formula (iteration {result['best_iteration']})",
    )
    seconds = time.perf_counter() - started
    from stlgan.formula.semantics import satisfied
    from stlgan.formula.size import formula_size

    truth = system.true_formula
    fresh = np.asarray(expert_demos.features, dtype=np.float64)
    acceptance = float(satisfied(learned, fresh, expert_demos.feature_names).mean())
    summary = {
        "formula": to_string(learned),
        "formula_unicode": to_string(learned, "unicode"),
        "formula_english": to_string(learned, "english"),
        "size": formula_size(learned).as_dict(),
        "true_formula": to_string(truth),
        "true_size": formula_size(truth).as_dict(),
        "expert_acceptance": acceptance,
        "policy_success_rate": ours["success_rate"],
        "expert_success_rate": expert["success_rate"],
        "best_iteration": result["best_iteration"],
        "run_dir": str(run_dir),
        "figure": str(figure),
        "seconds": round(seconds, 1),
    }
    if as_json:
        _print_json(summary)
        return
    print(f"learned formula (iteration {result['best_iteration']}): {formula_size(learned).summary()}")
    print(f"  ascii:    {summary['formula']}")
    print(f"  in words: {summary['formula_english']}")
    print(f"ground truth of navigation: {formula_size(truth).summary()}")
    print(f"  ascii:    {summary['true_formula']}")
    print(f"  in words: {to_string(truth, 'english')}")
    print(f"the learned formula accepts {acceptance:.1%} of {n_expert} fresh expert trajectories")
    print(
        f"success rate against the true formula: learned policy {ours['success_rate']:.1%} "
        f"({n_ours} episodes), expert {expert['success_rate']:.1%} ({n_expert} episodes)"
    )
    print(f"figure: {figure}   run folder: {run_dir}   ({seconds / 60:.1f} min)")

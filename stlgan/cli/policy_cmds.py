"""Commands on policies: train-policy, finetune, train-bc and evaluate.

Each parses its options, makes one library call (:mod:`stlgan.train.commands`,
:func:`stlgan.train.finetune.run_finetune`, :func:`stlgan.evaluate.evaluate_policy_file`) and
prints the result; torch and the trainers load only when a command runs.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from stlgan.cli._options import (
    AddOpt,
    ConfigOpt,
    DemosEnvOpt,
    Device,
    DeviceOpt,
    EnvOpt,
    EpochsOpt,
    FormulaOpt,
    JsonOpt,
    SeedOpt,
    SetOpt,
    StepsOpt,
    check_device,
    one_thread,
    overrides,
)
from stlgan.cli._progress import note, progress_log
from stlgan.cli.app import app


def _policy_progress(update: Any) -> Any:
    """The policy trainer's ``"policy"`` progress events on the bar, the robustness as its text."""
    return lambda e: update(e.done, e.total, f"robustness {e.metrics.get('robustness', float('nan')):+.3f}")


def _print_trained(result: dict[str, Any], as_json: bool) -> None:
    """A trained policy: its JSON on stdout, or one line on stderr."""
    if as_json:
        print(json.dumps(result, sort_keys=True))
    else:
        note(
            f"wrote {result['policy']}: satisfaction {result['satisfaction']:.1%}, "
            f"robustness {result['robustness_mean']:+.3f}"
        )


# ----------------------------------------------------------------------------------- train-policy
ModelsOpt = Annotated[
    list[Path] | None,
    typer.Option("--model", metavar="MODEL", help="Inference model file or run folder (repeatable)."),
]
EnvDataOpt = Annotated[
    Path | None,
    typer.Option(
        "--data",
        metavar="DEMOS",
        help="Demonstrations to sample environments from.",
        show_default="the system's own generator",
    ),
]
PolicyOutputOpt = Annotated[
    Path, typer.Option("-o", "--output", metavar="PATH", help="Policy file to write.")
]


@app.command("train-policy")
def train_policy_cmd(
    env: DemosEnvOpt = None, model: ModelsOpt = None, formula: FormulaOpt = None, add: AddOpt = None,
    config: ConfigOpt = None, data: EnvDataOpt = None, output: PolicyOutputOpt = Path("policy.pt"),
    set_: SetOpt = None, steps: StepsOpt = None, seed: SeedOpt = 0, device: DeviceOpt = Device.cpu,
    as_json: JsonOpt = False,
) -> None:  # fmt: skip
    """Train a policy that maximises the robustness of models and formulas (conjoined)."""
    from stlgan.train.commands import policy_config, resolve_system, train_policy_file

    system = resolve_system(env, data, "--data DEMOS")
    target = check_device(device)
    cfg = policy_config(config, overrides(set_, steps=steps), system=system.name, command="train-policy")
    with progress_log("training policy") as update:
        result = train_policy_file(
            system, output, model_paths=model or [], formula_paths=formula or [], rules=add or [],
            config=cfg, data_path=data, seed=seed, device=target, progress=_policy_progress(update),
        )  # fmt: skip
    _print_trained(result, as_json)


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
    from stlgan.envs import get_system
    from stlgan.train.commands import demonstrations_for, parse_rules, policy_config, read_formula_files
    from stlgan.train.finetune import run_finetune

    system, target = get_system(env), check_device(device)
    cfg = policy_config(config, overrides(set_, steps=steps), system=system.name, command="finetune")
    reference = None if data is None else demonstrations_for(system, data)[2]
    with progress_log("fine-tuning policy") as update:
        result = run_finetune(
            system, source, output, model_paths=list(model or []), formulas=read_formula_files(formula),
            rules=parse_rules(add), config=cfg, reference_features=reference,
            seed=seed, progress=_policy_progress(update), device=target,
        )  # fmt: skip
    _print_trained(result, as_json)


# --------------------------------------------------------------------------------------- evaluate
PolicyArg = Annotated[Path, typer.Argument(metavar="POLICY", help="Policy file or run folder.")]
JudgeFormulaOpt = Annotated[
    Path | None,
    typer.Option(
        "--formula",
        metavar="FILE",
        help="Formula file to judge by.",
        show_default="the system's ground truth, else the run's own formula",
    ),
]
EpisodesOpt = Annotated[int, typer.Option("-n", metavar="N", help="Number of episodes.")]


@app.command("evaluate")
def evaluate_cmd(
    policy_path: PolicyArg, env: EnvOpt, formula: JudgeFormulaOpt = None, n: EpisodesOpt = 1000,
    seed: SeedOpt = 0, as_json: JsonOpt = False,
) -> None:  # fmt: skip
    """Roll a policy out on fresh episodes: success rate and robustness against a formula.

    The formula is --formula, else the system's ground truth. The MuJoCo systems have none: they
    report the environment's reward, and the satisfaction of the run's own learned formula (the
    formula.stl beside the policy, or the policy's training objective) when there is one.
    """
    from stlgan.envs import get_system
    from stlgan.evaluate import evaluate_policy_file

    system = get_system(env)
    one_thread()
    result = evaluate_policy_file(system, policy_path, formula, n=n, seed=seed)
    print(json.dumps(result, sort_keys=True) if as_json else _evaluation_text(result))


def _evaluation_text(result: dict[str, Any]) -> str:
    """``stlgan evaluate``'s report: the formula and where it came from, then one line per summary."""
    if result["formula"] is None:
        lines = [
            "formula: none (the system has no ground truth and the policy no formula.stl; see --formula)"
        ]
    else:
        lines = [f"formula: {result['formula']}  ({result['formula_source']})", _summary_line("all", result)]
    if "reward_mean" in result:  # simulator systems (MuJoCo): the environment's own reward
        lines.append(
            f"{'reward':>10}: {result['reward_mean']:.2f} ± {result['reward_std']:.2f} per episode "
            f"(n = {result['n']})"
        )
    lines += [_summary_line(name, summary) for name, summary in result.get("situations", {}).items()]
    return "\n".join(lines)


def _summary_line(name: str, s: dict[str, Any]) -> str:
    return (
        f"{name:>10}: success {s['success_rate']:.1%}  robustness {s['robustness_mean']:+.3f} "
        f"± {s['robustness_std']:.3f}  (n = {s['n']})"
    )


# --------------------------------------------------------------------------------------- train-bc
BCDemosArg = Annotated[Path, typer.Argument(metavar="DEMOS", help="Demonstrations file (.npz) with actions.")]


@app.command("train-bc")
def train_bc_cmd(
    demos_path: BCDemosArg, env: DemosEnvOpt = None, output: PolicyOutputOpt = Path("bc.pt"),
    config: ConfigOpt = None, set_: SetOpt = None, epochs: EpochsOpt = None, seed: SeedOpt = 0,
    device: DeviceOpt = Device.cpu, as_json: JsonOpt = False,
) -> None:  # fmt: skip
    """Behavioural cloning baseline: the same LSTM, supervised on the demonstrations' actions."""
    from stlgan.train.commands import bc_config, resolve_system, train_bc_file

    system = resolve_system(env, demos_path)
    target = check_device(device)
    cfg = bc_config(config, overrides(set_, epochs=epochs), system=system.name)
    with progress_log("behavioural cloning") as update:
        result = train_bc_file(
            system, demos_path, output, config=cfg, seed=seed, device=target,
            progress=lambda e: update(e.done, e.total, f"mse {e.metrics['train_mse']:.4f}"),
        )  # fmt: skip
    if as_json:
        print(json.dumps(result, sort_keys=True))
    else:
        note(f"wrote {output}: train mse {result['train_mse']:.4f}, validation mse {result['val_mse']:.4f}")

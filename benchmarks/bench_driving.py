"""Driving results (paper §5.3): the learned formula with the speed-limit rule, then tightened to 4.

    python benchmarks/bench_driving.py --seed 0 --out scratch/bench_drive
    python benchmarks/bench_driving.py --summarise scratch/bench_drive/seed_*.json

1. Generate the paper-sized mixed data set (800 episodes, a quarter each of {positive, negative} ×
   {pedestrian, none}).
2. Run the adversarial loop with the rule ``G[0,57]((v_eg<=10) & (v_eg>-1))`` conjoined to TLINet
   (two Boolean layers, as the paper).
3. Evaluate the best policy on fresh episodes with the exact monitor: the share that stops fully
   before the crosswalk when a pedestrian crosses (``F(v_eg<0.01) & G(p_eg<40)``), the share that
   does not stop otherwise (``G(v_eg>1)``), and the share that keeps the speed limit.
4. Edit the learned formula as a person would (``replace v_eg<=10 → v_eg<=4``), fine-tune the policy
   on the edited formula (no expert data; the edited conjunct is a rule, weighted
   ``policy.rule_weight`` as ``stlgan finetune --add`` does) and measure the same shares, the limit
   now being 4.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
import yaml

RULE = "G[0,57] ((v_eg <= 10) & (v_eg > -1))"
STOP = "F[0,57] (v_eg < 0.01) & G[0,57] (p_eg < 40)"
GO = "G[0,57] (v_eg > 1)"


def shares(system, policy, limit: float, n: int, seed: int) -> dict:
    from stlgan.envs.rollout import rollout, sample_starts
    from stlgan.formula import parse
    from stlgan.formula.semantics import satisfied

    starts = sample_starts(system, n, np.random.default_rng(seed))
    with torch.no_grad():
        feats = rollout(system, policy, starts.x_ag0, starts.env_traj)[2].double().numpy()
    names = tuple(system.feature_names)
    masks = system.situations(starts.env_traj)
    ped, none = masks["pedestrian"], masks["none"]
    stop = satisfied(parse(STOP), feats, names)
    go = satisfied(parse(GO), feats, names)
    keeps = satisfied(parse(f"G[0,57] ((v_eg <= {limit}) & (v_eg > -1))"), feats, names)
    # v_eg(0) is drawn by the system (2.5–3.5 m/s), not chosen by the policy: the share that keeps
    # the limit from the first controlled step on.
    keeps_after_start = satisfied(parse(f"G[1,57] ((v_eg <= {limit}) & (v_eg > -1))"), feats, names)
    rules = satisfied(system.true_formula, feats, names)
    return {
        "n": n,
        "n_pedestrian": int(ped.sum()),
        "stops_for_pedestrian": float(stop[ped].mean()),
        "drives_on_without_pedestrian": float(go[none].mean()),
        "keeps_speed_limit": float(keeps.mean()),
        "keeps_speed_limit_after_t0": float(keeps_after_start.mean()),
        "limit": limit,
        "expert_rules": float(rules.mean()),
        "max_speed": float(feats[..., 1].max()),
    }


def summarise(paths: list[str]) -> None:
    """The Markdown table of docs/benchmarks.md from per-seed JSON files: mean ± std over seeds."""
    results = [json.loads(Path(p).read_text()) for p in paths]
    rows = [
        ("stops fully before the crosswalk when a pedestrian crosses", "stops_for_pedestrian", "≥ 95 %"),
        ("does not stop when none crosses (`G (v_eg > 1)`)", "drives_on_without_pedestrian", "≥ 95 %"),
        ("keeps the speed limit, `G[0,57]` (exact)", "keeps_speed_limit", "100 %"),
        ("all expert rules (`driving_rules`)", "expert_rules", ""),
    ]

    def cell(phase: str, key: str) -> str:
        values = 100.0 * np.array([r[phase][key] for r in results])
        return f"{values.mean():.1f} ± {values.std():.1f} %"

    more = all(r.get("limit_4_more") for r in results)  # --extra-finetune-steps on every seed
    extra = " edited to 4, then the second fine-tune |" if more else ""
    print(f"| share of rollouts | limit 10 (the loop's policy) | edited to 4, fine-tuned |{extra} bar |")
    print("|---|---|---|---|" + ("---|" if more else ""))
    for label, key, bar in rows:
        second = f" {cell('limit_4_more', key)} |" if more else ""
        print(f"| {label} | {cell('limit_10', key)} | {cell('limit_4', key)} |{second} {bar} |")
    print()
    print(f"seeds: {[r['seed'] for r in results]}, episodes per seed: {results[0]['limit_10']['n']}")
    for r in results:
        seconds = r["seconds"]
        print(
            f"- seed {r['seed']}: adversarial {seconds['adversarial']:.0f} s "
            f"({r['seconds_per_iteration']:.0f} s/iteration), fine-tune {seconds['finetune']:.0f} s, "
            f"max speed after tightening {r['limit_4']['max_speed']:.2f}; formula `{r['formula']}`"
        )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="scratch/bench_drive")
    parser.add_argument("--config", default="examples/configs/adversarial_driving.yaml")
    parser.add_argument("--demos", type=int, default=800)
    parser.add_argument("--iterations", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--finetune-steps", type=int, default=200)
    parser.add_argument(
        "--extra-finetune-steps",
        type=int,
        default=0,
        help="a second fine-tune phase (seed + 1) after the first",
    )
    parser.add_argument(
        "--use-iteration",
        type=int,
        default=None,
        help="edit and fine-tune this iteration's formula and policy instead of best/ (by DTW): "
        "the iteration a person reading the run's formulas would pick",
    )
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--summarise", nargs="*", help="print the table of these per-seed JSON files")
    args = parser.parse_args()
    if args.summarise:
        summarise(args.summarise)
        return
    torch.set_num_threads(args.threads)

    from stlgan.data import save_demonstrations
    from stlgan.envs import get_system
    from stlgan.formula import parse, to_string
    from stlgan.formula.edit import replace
    from stlgan.nn.inference_model import InferenceModel
    from stlgan.nn.policy import load_policy
    from stlgan.train.adversarial import AdversarialConfig, run_adversarial
    from stlgan.train.finetune import finetune_policy
    from stlgan.train.policy import PolicyConfig, build_objective, top_level_conjuncts

    out = Path(args.out) / f"seed_{args.seed}"
    out.mkdir(parents=True, exist_ok=True)
    system = get_system("driving")
    cfg = AdversarialConfig.from_dict(yaml.safe_load(Path(args.config).read_text()) or {})
    if args.iterations:
        cfg.iterations = args.iterations
    if RULE not in cfg.rules:
        cfg.rules = [*cfg.rules, RULE]
    times = {}
    t = time.perf_counter()
    demos = system.dataset(args.demos, np.random.default_rng(2000 + args.seed))
    save_demonstrations(out / "demos.npz", demos)
    times["generate"] = time.perf_counter() - t
    t = time.perf_counter()
    run = run_adversarial(
        system, demos, out / "run", config=cfg, seed=args.seed, data_path=str(out / "demos.npz"),
        resume=(out / "run" / "run.json").is_file(),
        progress=lambda e: e.phase == "done" and print(json.dumps(e.record.to_json()), flush=True),
    )  # fmt: skip
    times["adversarial"] = time.perf_counter() - t
    from stlgan import runs

    chosen = (
        out / "run" / "best"
        if args.use_iteration is None
        else runs.iteration_dir(out / "run", args.use_iteration)
    )
    policy, _ = load_policy(chosen / "policy.pt")
    model = InferenceModel.load(chosen / "model.pt")
    learned = model.decode()
    result = {
        "seed": args.seed,
        "config": cfg.to_dict(),
        "iterations": run["metrics"],
        "best_iteration": run["best_iteration"],
        "used_iteration": "best" if args.use_iteration is None else args.use_iteration,
        "formula": to_string(learned),
        "formula_unicode": to_string(learned, "unicode"),
        "limit_10": shares(system, policy, 10.0, args.episodes, 10_000 + args.seed),
    }
    edited = replace(learned, parse("v_eg <= 10"), parse("v_eg <= 4"))
    result["edited_formula"] = to_string(edited)
    t = time.perf_counter()
    # The conjuncts the edit changed are the person's requirements (rules, weighted
    # policy.rule_weight in the hinge); the rest is the learned formula as it was.
    unchanged = set(top_level_conjuncts(learned))
    edited_parts = top_level_conjuncts(edited)
    objective = build_objective(
        system,
        formulas=[p for p in edited_parts if p in unchanged],
        rules=[p for p in edited_parts if p not in unchanged],
    )
    tuned, metrics = finetune_policy(
        system, policy, objective,
        config=PolicyConfig(**{**cfg.policy_config().to_dict(), "steps": args.finetune_steps}),
        seed=args.seed,
    )  # fmt: skip
    times["finetune"] = time.perf_counter() - t
    from stlgan.nn.policy import save_policy

    save_policy(
        out / "tuned_limit4.pt", tuned, {"system": system.name, "state_names": list(system.state_names)}
    )
    result["limit_4"] = shares(system, tuned, 4.0, args.episodes, 10_000 + args.seed)
    if args.extra_finetune_steps:
        t = time.perf_counter()
        more = PolicyConfig(
            **{**cfg.policy_config().to_dict(), "steps": args.extra_finetune_steps, "batch_size": 64}
        )
        tuned, _ = finetune_policy(system, tuned, objective, config=more, seed=args.seed + 1)
        times["extra_finetune"] = time.perf_counter() - t
        result["limit_4_more"] = shares(system, tuned, 4.0, args.episodes, 10_000 + args.seed)
    result["seconds"] = {k: round(v, 1) for k, v in times.items()}
    result["seconds_per_iteration"] = round(times["adversarial"] / max(1, len(run["metrics"])), 1)
    suffix = "" if args.use_iteration is None else f"_iter{args.use_iteration}"
    (out.parent / f"seed_{args.seed}{suffix}.json").write_text(json.dumps(result, indent=1, sort_keys=True))
    print(
        json.dumps(
            {
                k: result.get(k)
                for k in ("formula", "edited_formula", "limit_10", "limit_4", "limit_4_more", "seconds")
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()

"""The adversarial loop on navigation with tiny sizes: run folder, best, resume = uninterrupted run."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from stlgan import runs
from stlgan.data import load_demonstrations, save_demonstrations
from stlgan.envs import get_system
from stlgan.errors import ArtifactError, ConfigError
from stlgan.formula import parse_file
from stlgan.nn.policy import load_policy
from stlgan.train.adversarial import AdversarialConfig, run_adversarial
from tests.configs import tiny_adversarial, tiny_inference


@pytest.fixture(scope="module")
def demos_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("data") / "nav.npz"
    save_demonstrations(path, get_system("navigation").expert(10, np.random.default_rng(7)))
    return path


def without_times(records):
    return [{k: v for k, v in r.items() if k != "seconds"} for r in records]


def test_one_iteration_writes_a_complete_run_folder(tmp_path, demos_path):
    system = get_system("navigation")
    run_dir = tmp_path / "run"
    result = run_adversarial(
        system,
        load_demonstrations(demos_path),
        run_dir,
        config=tiny_adversarial(1),
        seed=1,
        data_path=str(demos_path),
    )
    assert result["iterations"] == 1 and result["best_iteration"] == 0
    info = runs.read_run(run_dir)
    assert info["kind"] == "adversarial" and info["env"] == "navigation" and info["seed"] == 1
    assert info["data"]["sha256"] == runs.file_sha256(demos_path)
    (record,) = runs.read_metrics(run_dir)
    for key in ("train_mcr", "margin", "policy_robustness", "dtw_score", "success_rate", "formula"):
        assert key in record
    assert record["dtw_score"] < 0 and 0.0 <= record["success_rate"] <= 1.0
    folder = runs.iteration_dir(run_dir, 0)
    for name in ("formula.stl", "model.pt", "policy.pt", "rollouts.npz"):
        assert (folder / name).is_file(), name
    formula = parse_file(str(run_dir / "best" / "formula.stl"))
    assert formula.signals() <= set(system.feature_names)
    assert runs.resolve_policy_path(run_dir) == run_dir / "best" / "policy.pt"
    assert runs.resolve_model_path(run_dir) == run_dir / "best" / "model.pt"
    _, meta = load_policy(runs.resolve_policy_path(run_dir))
    assert meta["system"] == "navigation"
    with np.load(folder / "rollouts.npz") as data:  # the policy's rollouts joined the negative pool
        assert data["features"].shape == (10, system.horizon + 1, system.n_features)


class Interrupt(Exception):
    pass


def test_interrupted_run_resumes_to_the_same_result_as_an_uninterrupted_one(tmp_path, demos_path):
    system = get_system("navigation")
    demos = load_demonstrations(demos_path)
    straight = run_adversarial(system, demos, tmp_path / "a", config=tiny_adversarial(2), seed=3)

    def interrupt_in_second_iteration(event):
        if event.iteration == 1 and event.phase == "policy":
            raise Interrupt

    with pytest.raises(Interrupt):
        run_adversarial(
            system,
            demos,
            tmp_path / "b",
            config=tiny_adversarial(2),
            seed=3,
            progress=interrupt_in_second_iteration,
        )
    assert len(runs.read_metrics(tmp_path / "b")) == 1  # only iteration 0 is complete
    resumed = run_adversarial(system, demos, tmp_path / "b", resume=True)
    assert resumed["iterations"] == 2
    assert without_times(resumed["metrics"]) == without_times(straight["metrics"])
    a, _ = load_policy(tmp_path / "a" / "iter_001" / "policy.pt")
    b, _ = load_policy(tmp_path / "b" / "iter_001" / "policy.pt")
    assert all(
        torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values(), strict=True)
    )
    # Resuming a finished run with more iterations extends it.
    longer = run_adversarial(system, demos, tmp_path / "b", resume=True, iterations=3)
    assert longer["iterations"] == 3 and (tmp_path / "b" / "iter_002" / "policy.pt").is_file()


def test_bad_run_folders_are_refused(tmp_path, demos_path):
    system = get_system("navigation")
    demos = load_demonstrations(demos_path)
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "something.txt").write_text("x")
    with pytest.raises(ArtifactError, match="not empty; pass --resume"):
        run_adversarial(system, demos, busy, config=tiny_adversarial())
    with pytest.raises(ArtifactError, match="not an stlgan run folder"):
        run_adversarial(system, demos, busy, resume=True)
    with pytest.raises(ArtifactError, match="not a run folder with a policy"):
        runs.resolve_policy_path(busy)


@pytest.mark.parametrize("warm", [True, False])
def test_inference_warm_start_is_a_choice(tmp_path, demos_path, monkeypatch, warm):
    import stlgan.train.loop as adversarial
    from stlgan.nn.config import TLINetConfig

    started_from = []
    real = adversarial.train_inference

    def recording(model_or_config, *args, **kwargs):
        started_from.append("config" if isinstance(model_or_config, TLINetConfig) else "model")
        return real(model_or_config, *args, **kwargs)

    monkeypatch.setattr(adversarial, "train_inference", recording)
    config = AdversarialConfig.from_dict(
        {**tiny_adversarial(2).to_dict(), "warm_start_inference": warm, "accumulate_formulas": False}
    )
    run_adversarial(
        get_system("navigation"), load_demonstrations(demos_path), tmp_path / "run", config=config, seed=2
    )
    assert started_from == ["config", "model" if warm else "config"]


def test_accumulated_formulas_tighten_the_specification_and_resume_exactly(tmp_path, demos_path):
    from stlgan.formula import parse
    from stlgan.formula.edit import top_level_conjuncts
    from stlgan.formula.semantics import robustness
    from stlgan.nn.inference_model import InferenceModel

    system = get_system("navigation")
    demos = load_demonstrations(demos_path)
    config = AdversarialConfig.from_dict(
        {**tiny_adversarial(3).to_dict(), "accumulate_formulas": True, "minimize_formula": False}
    )
    straight = run_adversarial(system, demos, tmp_path / "a", config=config, seed=4)
    records = straight["metrics"]
    assert records[0]["counterexamples"] is None and isinstance(records[1]["counterexamples"], int)
    assert all("accumulated" not in r and "minimization" not in r for r in records)
    names = tuple(system.feature_names)
    for k in (1, 2):
        model = InferenceModel.load(runs.iteration_dir(tmp_path / "a", k) / "model.pt")
        # Iteration k's frozen part is exactly the earlier iterations' learned formulas.
        earlier = [
            str(part)
            for r in records[:k]
            if r["learned"] != "true"
            for part in top_level_conjuncts(parse(r["learned"]))
        ]
        assert [str(f) for f in model.rule_formulas] == earlier
        # The model's formula is the conjunction: wherever an earlier conjunct fails, so does it.
        pool = np.concatenate(
            [np.load(runs.iteration_dir(tmp_path / "a", j) / "rollouts.npz")["features"] for j in range(3)]
        )
        combined = robustness(parse(records[k]["formula"]), pool, names)
        for earlier in records[:k]:
            assert np.all(combined <= robustness(parse(earlier["learned"]), pool, names) + 1e-9)

    def interrupt(event):
        if event.iteration == 2 and event.phase == "inference":
            raise Interrupt

    with pytest.raises(Interrupt):
        run_adversarial(system, demos, tmp_path / "b", config=config, seed=4, progress=interrupt)
    resumed = run_adversarial(system, demos, tmp_path / "b", resume=True)
    assert without_times(resumed["metrics"]) == without_times(records)


def test_the_loop_minimises_its_formula_keeps_the_rules_trains_on_it_and_resumes_exactly(
    tmp_path, demos_path, monkeypatch
):
    import stlgan.train.accumulation as accumulation
    import stlgan.train.loop as loop_module
    from stlgan.formula import parse
    from stlgan.formula.edit import top_level_conjuncts
    from stlgan.formula.semantics import satisfied
    from stlgan.nn.inference_model import InferenceModel

    system = get_system("navigation")
    demos = load_demonstrations(demos_path)
    rule = "G[0,24] (p_y > -5)"
    config = AdversarialConfig.from_dict(
        {
            **tiny_adversarial(3).to_dict(),
            "rules": [rule],
            "max_conjuncts": 1,
            "minimize_tighten": False,  # (tightening is minimize's own test)
            "inference": {**tiny_inference(eval_every=1), "epochs": 10, "n_predicates": 20},
        }
    )
    trained_on, measured_on = [], []
    real_objective, real_minimize = loop_module.build_objective, accumulation.minimize

    def recording_objective(system, **parts):
        trained_on.append([str(f) for f in parts.get("formulas", [])])
        return real_objective(system, **parts)

    def recording_minimize(formula, signals, names, labels, **options):
        measured_on.append((signals, labels))
        return real_minimize(formula, signals, names, labels, **options)

    monkeypatch.setattr(loop_module, "build_objective", recording_objective)
    monkeypatch.setattr(accumulation, "minimize", recording_minimize)
    straight = run_adversarial(system, demos, tmp_path / "a", config=config, seed=5)
    records = straight["metrics"]
    names = tuple(system.feature_names)
    assert len(measured_on) == 3
    for k, record in enumerate(records):
        kept = top_level_conjuncts(parse(record["accumulated"]))
        formula = parse(record["formula"])
        # the rule is always there, the learned part keeps its budget, the file is what trained
        assert [str(p) for p in top_level_conjuncts(formula)] == [*map(str, kept), rule]
        assert len(kept) == 1 and record["size"]["conjuncts"] == 2
        assert parse_file(runs.iteration_dir(tmp_path / "a", k) / "formula.stl") == formula
        assert trained_on[k] == [str(formula)]
        summary = record["minimization"]
        assert summary["size_after"] == record["size"]
        assert summary["size_before"]["conjuncts"] >= summary["size_after"]["conjuncts"]
        # measured on the positives and the whole pool (10 random rollouts, then 10 per iteration),
        # less the traces the rule rejects (their verdict does not depend on the learned part)
        signals, labels = measured_on[k]
        assert (int((labels == 1).sum()), int((labels == -1).sum())) == (10, summary["negatives"])
        assert summary["positives"] == 10 and 10 * k < summary["negatives"] <= 10 + 10 * k
        assert satisfied(parse(rule), signals, names).all()
        if summary["over_budget"] == 0:
            assert summary["mcr_after"] <= summary["mcr_before"]
        # no kept conjunct is idle: each rejects a negative that every other one accepts
        verdicts = np.stack([satisfied(part, signals, names) for part in kept])
        negatives = labels == -1
        for i in range(len(kept)):
            others = np.delete(verdicts, i, axis=0).all(axis=0)
            assert np.any(negatives & others & ~verdicts[i]), (k, str(kept[i]))
        if k > 0:  # iteration k froze exactly what iteration k-1 kept, after the rule
            model = InferenceModel.load(runs.iteration_dir(tmp_path / "a", k) / "model.pt")
            previous = top_level_conjuncts(parse(records[k - 1]["accumulated"]))
            assert [str(f) for f in model.rule_formulas] == [rule, *map(str, previous)]
    assert parse_file(tmp_path / "a" / "best" / "formula.stl") == parse(records[-1]["formula"])
    # both kinds of removal happened: an idle conjunct, and one over the budget
    assert sum(r["minimization"]["removed"] for r in records) > 0
    assert sum(r["minimization"]["over_budget"] for r in records) > 0

    def interrupt(event):
        if event.iteration == 2 and event.phase == "policy":
            raise Interrupt

    with pytest.raises(Interrupt):
        run_adversarial(system, demos, tmp_path / "b", config=config, seed=5, progress=interrupt)
    resumed = run_adversarial(system, demos, tmp_path / "b", resume=True)
    assert without_times(resumed["metrics"]) == without_times(records)
    a, _ = load_policy(tmp_path / "a" / "iter_002" / "policy.pt")
    b, _ = load_policy(tmp_path / "b" / "iter_002" / "policy.pt")
    assert all(
        torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values(), strict=True)
    )


def test_a_size_budget_needs_the_minimisation():
    with pytest.raises(ConfigError, match="max_conjuncts needs minimize_formula: true"):
        AdversarialConfig.from_dict({"max_conjuncts": 4, "minimize_formula": False})
    with pytest.raises(ConfigError, match="max_conjuncts: must be ≥ 1, got 0"):
        AdversarialConfig.from_dict({"max_conjuncts": 0})


def test_counterexamples_come_first_in_the_negative_sample():
    from stlgan.formula import parse
    from stlgan.train.accumulation import counterexamples_first

    # One feature; the frozen rule G[0,1](x > 0) accepts traces 0, 2, 4 and rejects 1, 3, 5, 6, 7.
    values = np.array([1.0, -1.0, 2.0, -2.0, 3.0, -3.0, -4.0, -5.0])
    negatives = np.repeat(values[:, None, None], 2, axis=1)
    rng = np.random.default_rng(0)
    chosen, n_counter = counterexamples_first(negatives, [parse("G[0,1](x > 0)")], ("x",), 5, rng)
    assert n_counter == 3 and len(chosen) == 5 and len(set(chosen.tolist())) == 5
    assert {0, 2, 4} <= set(chosen.tolist())
    chosen, _ = counterexamples_first(negatives, [parse("G[0,1](x > 0)")], ("x",), 2, rng)
    assert set(chosen.tolist()) <= {0, 2, 4} and len(chosen) == 2


def test_config_refuses_unknown_keys():
    with pytest.raises(ConfigError, match="iteration: unknown key; known keys: iterations"):
        AdversarialConfig.from_dict({"iteration": 3})
    with pytest.raises(ConfigError, match="policy.step: unknown key"):
        AdversarialConfig.from_dict({"policy": {"step": 3}})
    with pytest.raises(ConfigError, match="inference.epoch: unknown key"):
        AdversarialConfig.from_dict({"inference": {"epoch": 3}})
    with pytest.raises(ConfigError, match="warm_start_inference: must be true or false"):
        AdversarialConfig.from_dict({"warm_start_inference": "no"})
    with pytest.raises(ConfigError, match="accumulate_formulas: must be true or false"):
        AdversarialConfig.from_dict({"accumulate_formulas": 1})


def test_the_loop_never_changes_the_callers_config(tmp_path, demos_path):
    config = tiny_adversarial(1)
    before = config.to_dict()
    result = run_adversarial(
        get_system("navigation"),
        load_demonstrations(demos_path),
        tmp_path / "run",
        config=config,
        iterations=2,
    )
    assert result["iterations"] == 2 and config.to_dict() == before and config.iterations == 1


def test_tlinet_and_the_policy_train_on_the_loops_device(tmp_path, demos_path, monkeypatch):
    import stlgan.train.loop as loop

    seen = []
    real_inference, real_policy = loop.train_inference, loop.train_policy

    def inference_on(*args, **kwargs):
        seen.append(("tlinet", kwargs["device"], kwargs["training"].epochs))
        return real_inference(*args, **kwargs)

    def policy_on(*args, **kwargs):
        seen.append(("policy", kwargs["device"], kwargs["config"].steps))
        return real_policy(*args, **kwargs)

    monkeypatch.setattr(loop, "train_inference", inference_on)
    monkeypatch.setattr(loop, "train_policy", policy_on)
    demos = load_demonstrations(demos_path)
    run_adversarial(
        get_system("navigation"), demos, tmp_path / "run", config=tiny_adversarial(1), device="cpu"
    )
    assert seen == [("tlinet", "cpu", 3), ("policy", "cpu", 3)]


def test_example_configs_load():
    from pathlib import Path

    import yaml

    from stlgan.config import TLINetSettings, load_config
    from stlgan.train.adversarial import load_adversarial_config
    from stlgan.train.bc import BCConfig
    from stlgan.train.policy import PolicyConfig

    root = Path(__file__).resolve().parents[2] / "examples" / "configs"
    nav = load_adversarial_config(root / "adversarial_navigation.yaml")
    assert nav.tlinet_config(5, 24).n_features == 5
    assert nav.accumulate_formulas and nav.selection == "last" and nav.policy_objective == "formula"
    paper = load_adversarial_config(root / "adversarial_navigation_paper.yaml")
    assert not paper.accumulate_formulas and paper.selection == "dtw" and paper.policy_objective == "network"
    driving = load_adversarial_config(root / "adversarial_driving.yaml")
    assert len(driving.tlinet_config(4, 57).boolean) == 2 and driving.rules
    reacher = load_adversarial_config(root / "adversarial_reacher.yaml")
    assert reacher.policy.objective == "expert" and reacher.policy.control_weight == 10
    PolicyConfig.from_dict(yaml.safe_load((root / "policy.yaml").read_text()))
    BCConfig.from_dict(yaml.safe_load((root / "bc.yaml").read_text()))
    for name in ("tlinet.yaml", "tlinet-driving.yaml"):
        load_config(root / name, TLINetSettings).architecture(4, 57)

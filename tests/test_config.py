"""The typed config layer: strict models, one loader, dotted overrides, limits, hostile files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stlgan.config import (
    AdversarialConfig,
    BCConfig,
    LearnedDynamicsConfig,
    PolicyConfig,
    TLINetConfig,
    TLINetSettings,
    TLINetTraining,
    load_config,
)
from stlgan.errors import ConfigError

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "configs"

#: run.json's config as stlgan 0.1 (before the config layer) wrote it: partial sections
OLD_RUN_CONFIG = {
    "accumulate_formulas": True,
    "boolean_layers": 1,
    "conjunct_coverage": 0.98,
    "inference": {"boolean": [{"type": "and", "width": 1}], "epochs": 100, "n_predicates": 20},
    "iterations": 2,
    "policy": {"batch_size": 64, "margin": 0.1, "objective": "hinge", "steps": 300},
    "policy_objective": "formula",
    "random_negatives": None,
    "rollouts_per_iteration": None,
    "rules": [],
    "selection": "last",
    "tighten_conjuncts": False,
    "warm_start_inference": True,
}
#: a model bundle's stored config as stlgan 0.1 wrote it: architecture and training together
OLD_BUNDLE_CONFIG = {
    "batch_size": 64, "beta": 2.5, "bimodal_weight": 0.1, "boolean": [{"type": "and", "width": 1}],
    "coords": None, "dtype": "float64", "epochs": 100, "eval_every": 10, "h": 1.0, "horizon": 24,
    "init": "search", "l2_weight": 0.0, "lr": 0.1, "margin_weight": 0.001, "n_features": 5,
    "n_predicates": 20, "normalize": True, "predicate": "coordinate", "straight_through": True,
    "temporal": [{"tau": 2.0, "type": "learned"}], "type_lr_scale": 0.1, "val_split": 0.2,
}  # fmt: skip


def _problems(excinfo: pytest.ExceptionInfo[ConfigError]) -> list[str]:
    return str(excinfo.value).splitlines()


# ------------------------------------------------------------------------------ the example files
@pytest.mark.parametrize(
    ("name", "model"),
    [
        ("adversarial_navigation.yaml", AdversarialConfig),
        ("adversarial_navigation_paper.yaml", AdversarialConfig),
        ("adversarial_driving.yaml", AdversarialConfig),
        ("adversarial_reacher.yaml", AdversarialConfig),
        ("policy.yaml", PolicyConfig),
        ("bc.yaml", BCConfig),
        ("tlinet.yaml", TLINetSettings),
        ("tlinet-driving.yaml", TLINetSettings),
    ],
)
def test_every_example_config_loads_and_round_trips(name, model):
    config = load_config(EXAMPLES / name, model)
    assert model.from_dict(config.to_dict()) == config


def test_the_old_run_json_and_bundle_configs_still_load():
    stored = AdversarialConfig.from_dict(OLD_RUN_CONFIG, where="run.json")
    fresh = load_config(EXAMPLES / "adversarial_navigation.yaml", AdversarialConfig, ["iterations=2"])
    assert stored == fresh
    bundle = TLINetConfig.from_dict(OLD_BUNDLE_CONFIG)
    assert bundle == stored.tlinet_config(5, 24)
    assert stored.inference.training() == TLINetTraining(epochs=100)
    old_dynamics = {
        "rounds": 2, "iterations_per_round": 4, "real_rollouts": 100, "dynamics_epochs": 30,
        "exploration_episodes": 200, "selection_episodes": 200,
    }  # fmt: skip
    assert LearnedDynamicsConfig.from_dict(old_dynamics).to_dict() == old_dynamics


# --------------------------------------------------------------------------------------- strictness
@pytest.mark.parametrize(
    ("data", "expected"),
    [
        ({"steps": True}, "steps: must be an integer, got True"),
        ({"steps": 2.0}, "steps: must be an integer, got 2.0"),
        ({"steps": "300"}, "steps: must be an integer, got '300'"),
        ({"lr": "0.1"}, "lr: must be a number, got '0.1'"),
        ({"lr": False}, "lr: must be a number, got False"),
        ({"lr": float("nan")}, "lr: must be a finite number, got nan"),
        ({"margin": float("inf")}, "margin: must be a finite number, got inf"),
        ({"grad_clip": "x"}, "grad_clip: must be a number, got 'x'"),
        ({"steps": 0}, "steps: must be ≥ 1, got 0"),
        ({"lr": 0}, "lr: must be > 0, got 0"),
        ({"expert_quantile": 2}, "expert_quantile: must be ≤ 1, got 2"),
        ({"objective": "max"}, "objective: must be one of 'hinge', 'mean' or 'expert', got 'max'"),
        ({"stepz": 3}, "stepz: unknown key; known keys: steps, batch_size, lr,"),
    ],
)
def test_wrong_types_and_values_name_the_field_and_what_was_expected(data, expected):
    with pytest.raises(ConfigError) as info:
        PolicyConfig.from_dict(data)
    assert _problems(info)[0].startswith(expected)


def test_every_problem_of_a_file_is_one_line_naming_the_file(tmp_path):
    path = tmp_path / "run.yaml"
    path.write_text(
        "policy:\n  steps: 0\n  lr: .nan\ninference:\n  epochs: true\n  tau: 1\nselection: best\n"
    )
    with pytest.raises(ConfigError) as info:
        load_config(path, AdversarialConfig)
    lines = _problems(info)
    assert lines == [
        f"{path}: inference.epochs: must be an integer, got True",
        f"{path}: inference.tau: unknown key; known keys: " + ", ".join(TLINetSettings.model_fields),
        f"{path}: policy.steps: must be ≥ 1, got 0",
        f"{path}: policy.lr: must be a finite number, got nan",
        f"{path}: selection: must be one of 'dtw' or 'last', got 'best'",
    ]


def test_configs_are_frozen_and_copies_are_validated():
    config = AdversarialConfig()
    with pytest.raises(Exception, match="frozen"):
        config.iterations = 3  # type: ignore[misc]
    assert isinstance(config.rules, tuple)
    changed = config.replace(iterations=3, rules=["G[0,5] (x > 0)"])
    assert (changed.iterations, changed.rules, config.iterations, config.rules) == (
        3,
        ("G[0,5] (x > 0)",),
        8,
        (),
    )
    with pytest.raises(ConfigError, match="iterations: must be ≥ 1"):
        config.replace(iterations=0)


def test_adding_a_field_is_one_line():
    # what an engineer adding (say) early stopping writes: a field with a default and a bound
    from pydantic import Field

    class WithPatience(TLINetTraining):
        patience: int | None = Field(None, ge=1)

    assert WithPatience.from_dict({"patience": 5, "epochs": 3}).patience == 5
    with pytest.raises(ConfigError, match="patience: must be ≥ 1"):
        WithPatience.from_dict({"patience": 0})


# ---------------------------------------------------------------------------------------- overrides
def test_dotted_overrides_reach_into_sections_and_parse_yaml_values(tmp_path):
    config = load_config(
        EXAMPLES / "adversarial_driving.yaml",
        AdversarialConfig,
        [
            "policy.steps=7",
            "inference.epochs=3",
            "inference.boolean=[{width: 1, type: and}]",
            "conjunct_coverage=0.5",
            "random_negatives=",
            ("iterations", 2),
        ],
    )
    assert (config.policy.steps, config.inference.epochs, config.iterations) == (7, 3, 2)
    assert config.policy.batch_size == 64  # the file's other keys stay
    assert config.tlinet_config(4, 57).boolean[0].type == "and"
    assert config.conjunct_coverage == 0.5 and config.random_negatives is None
    assert load_config(None, AdversarialConfig, ["policy.lr=1e-2"]).policy.lr == 0.01
    path = tmp_path / "policy.yaml"
    path.write_text("lr: 1e-2\n")  # YAML 1.1: text, not a number; the message says how to write it
    with pytest.raises(ConfigError, match="lr: must be a number .YAML reads 1e-2 as text: write it with"):
        load_config(path, PolicyConfig)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        (
            "policy.stepz=3",
            "--set policy.stepz: unknown key 'stepz' in policy; known keys: steps, batch_size",
        ),
        ("polcy.steps=3", "--set polcy.steps: unknown key 'polcy' in the config; known keys: iterations"),
        ("iterations.x=3", "--set iterations.x: iterations is not a section with keys"),
        ("policy", "--set 'policy': expected KEY=VALUE"),
        ("policy.steps=[", "--set policy.steps: the value is not valid YAML"),
        ("policy.steps=abc", "policy.steps: must be an integer, got 'abc'"),
    ],
)
def test_bad_overrides_are_refused_with_the_known_keys(override, message):
    with pytest.raises(ConfigError) as info:
        load_config(None, AdversarialConfig, [override])
    assert message in str(info.value)


def test_a_file_of_one_section_reads_as_that_section(tmp_path):
    path = tmp_path / "policy.yaml"
    path.write_text("policy:\n  steps: 9\n")
    assert load_config(path, PolicyConfig, ["lr=0.5"], section="policy") == PolicyConfig(steps=9, lr=0.5)


# ----------------------------------------------------------------------------------- hostile files
def test_hostile_files_are_refused_in_one_line(tmp_path):
    cases = {
        "binary.yaml": (bytes(range(256)) * 4, "not a text (UTF-8) file"),
        "nul.yaml": (b"steps: 3\x00\n", "NUL bytes"),
        "deep_lists.yaml": (b"[" * 10_000 + b"]" * 10_000, "nested deeper than"),
        "deep_maps.yaml": (b"a: {" * 10_000 + b"}" * 10_000, "nested deeper than"),
        "deep_block.yaml": (b"".join(b"  " * i + b"k:\n" for i in range(200)), "nested deeper than"),
        "huge.yaml": (b"# " + b"x" * (2 << 20), "not a config file"),
        "python.yaml": (b"steps: !!python/object/apply:os.system ['true']\n", "not valid YAML"),
        "list.yaml": (b"- 1\n- 2\n", "expected a mapping of settings, got list"),
    }
    for name, (content, message) in cases.items():
        path = tmp_path / name
        path.write_bytes(content)
        with pytest.raises(ConfigError) as info:
            load_config(path, PolicyConfig)
        text = str(info.value)
        assert message in text and text.startswith(str(path)) and len(text) < 400, (name, text)
    with pytest.raises(ConfigError, match="cannot read config"):
        load_config(tmp_path / "missing.yaml", PolicyConfig)


def test_a_flood_of_problems_is_capped(tmp_path):
    path = tmp_path / "many.yaml"
    path.write_text("rules: [" + ", ".join(["[1]"] * 500) + "]\n")
    with pytest.raises(ConfigError) as info:
        load_config(path, AdversarialConfig)
    lines = _problems(info)
    assert len(lines) == 21 and lines[-1].endswith("and 480 more problems")


# ------------------------------------------------------------------------------------------ limits
@pytest.mark.parametrize(
    ("model", "data", "message"),
    [
        (PolicyConfig, {"hidden_size": 10**7}, "hidden_size: must be ≤ 4096"),
        (PolicyConfig, {"batch_size": 10**9}, "batch_size: must be ≤ 100000"),
        (PolicyConfig, {"num_layers": 1000}, "num_layers: must be ≤ 16"),
        (BCConfig, {"hidden_size": 10**7}, "hidden_size: must be ≤ 4096"),
        (TLINetSettings, {"n_predicates": 10**8}, "n_predicates: must be ≤ 4096"),
        (TLINetSettings, {"boolean": [{"width": 10**8}, {"width": 1}]}, "boolean[0].width: must be ≤ 4096"),
        (TLINetSettings, {"batch_size": 10**12}, "batch_size: must be ≤ 1000000"),
        (AdversarialConfig, {"rollouts_per_iteration": 10**12}, "rollouts_per_iteration: must be ≤ 1000000"),
    ],
)
def test_sizes_are_bounded_by_documented_limits(model, data, message):
    with pytest.raises(ConfigError, match=message.replace("[", r"\[")):
        model.from_dict(data)


def test_policy_training_that_cannot_fit_is_refused_before_allocating(monkeypatch):
    import torch

    from stlgan.envs import get_system
    from stlgan.formula import parse
    from stlgan.nn.objective import build_objective
    from stlgan.train.policy import train_policy

    system = get_system("navigation")
    objective = build_objective(system, formulas=[parse("G[0,24] (p_y < 4)")])
    huge = PolicyConfig(hidden_size=4096, num_layers=16, batch_size=100_000)
    allocated = []
    monkeypatch.setattr(torch.nn.LSTM, "__init__", lambda *a, **k: allocated.append(1) or None)
    with pytest.raises(ConfigError, match=r"training the policy would need about [\d,.]+ GiB of memory"):
        train_policy(system, objective, config=huge)
    assert not allocated
    monkeypatch.setenv("STLGAN_MEMORY_LIMIT_GB", "0.01")  # 10 MiB: even a modest batch is refused
    with pytest.raises(ConfigError, match="more than the 10 MiB available"):
        train_policy(system, objective, config=PolicyConfig(hidden_size=256, batch_size=512))
    monkeypatch.setenv("STLGAN_MEMORY_LIMIT_GB", "lots")
    with pytest.raises(ConfigError, match="STLGAN_MEMORY_LIMIT_GB='lots'"):
        train_policy(system, objective, config=PolicyConfig())


def test_tlinet_and_bc_training_that_cannot_fit_are_refused(monkeypatch):
    from stlgan.envs import get_system
    from stlgan.nn.config import default_config
    from stlgan.train.bc import train_bc
    from stlgan.train.inference import train_inference

    rng = np.random.default_rng(0)
    pos, neg = rng.normal(size=(20, 58, 4)), rng.normal(size=(20, 58, 4))
    wide = default_config(4, 57, n_predicates=4096, temporal=[{}, {}])
    with pytest.raises(ConfigError, match="training TLINet would need about"):
        train_inference(wide, pos, neg, ("a", "b", "c", "d"), training=TLINetTraining(batch_size=100_000))
    system = get_system("navigation")
    demos = system.expert(4, np.random.default_rng(0))
    with pytest.raises(ConfigError, match="behavioural cloning would need about"):
        train_bc(system, demos, config=BCConfig(hidden_size=4096, num_layers=16, batch_size=100_000))

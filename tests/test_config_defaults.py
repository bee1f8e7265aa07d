"""Per-system defaults (stlgan/config/defaults/<system>.yaml): shipped, valid, and the base layer."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from stlgan.config import AdversarialConfig, BCConfig, PolicyConfig
from stlgan.config import defaults as system_defaults_module
from stlgan.config.defaults import (
    COMMAND_SECTIONS,
    DynamicsDefaults,
    command_config,
    deep_merge,
    system_defaults,
    systems_with_defaults,
)
from stlgan.data import save_demonstrations
from stlgan.envs import get_system, list_systems
from stlgan.errors import ConfigError
from tests.cli.support import run_main as run
from tests.configs import tiny_policy

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "configs"
MODELS = {
    "adversarial": AdversarialConfig,
    "finetune": PolicyConfig,
    "train-policy": PolicyConfig,
    "train-bc": BCConfig,
    "learned-dynamics": DynamicsDefaults,
}
TINY_POLICY = tiny_policy(steps=2)


@pytest.fixture
def fake_defaults(monkeypatch):
    """Replace the shipped defaults by ``{system: {section: mapping}}`` for one test."""

    def install(table):
        monkeypatch.setattr(system_defaults_module, "_read", lambda system: table.get(system, {}))

    return install


def test_every_shipped_defaults_file_is_for_a_system_and_every_section_validates():
    shipped = systems_with_defaults()
    assert "navigation" in shipped
    assert set(shipped) <= set(list_systems())
    assert set(MODELS) == set(COMMAND_SECTIONS)
    for system in shipped:
        for section, model in MODELS.items():
            config = command_config(section, system, None, model=model)
            assert model.from_dict(config.to_dict()) == config


def test_the_example_configs_still_load_over_their_systems_defaults():
    for name, system in [
        ("adversarial_navigation.yaml", "navigation"),
        ("adversarial_navigation_paper.yaml", "navigation"),
        ("adversarial_driving.yaml", "driving"),
        ("adversarial_reacher.yaml", "mujoco-reacher"),
    ]:
        layered = command_config("adversarial", system, EXAMPLES / name)
        alone = AdversarialConfig.from_dict(yaml.safe_load((EXAMPLES / name).read_text()))
        for key, value in yaml.safe_load((EXAMPLES / name).read_text()).items():
            if not isinstance(value, dict):  # every key the file sets is the file's
                assert getattr(layered, key) == getattr(alone, key), (name, key)


def test_deep_merge_merges_sections_key_by_key_and_replaces_lists_and_values():
    base = {"a": 1, "s": {"x": 1, "y": [1, 2]}, "t": {"k": 1}}
    over = {"s": {"y": [3]}, "t": None, "b": 2}
    assert deep_merge(base, over) == {"a": 1, "s": {"x": 1, "y": [3]}, "t": None, "b": 2}
    assert base == {"a": 1, "s": {"x": 1, "y": [1, 2]}, "t": {"k": 1}}  # unchanged


def test_layers_defaults_then_file_then_set_then_flags(tmp_path, fake_defaults):
    fake_defaults(
        {
            "sys": {
                "adversarial": {
                    "iterations": 7,
                    "conjunct_coverage": 0.9,
                    "policy": {"steps": 40, "lr": 0.01},
                }
            }
        }
    )
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump({"iterations": 5, "policy": {"steps": 30}}))
    config = command_config("adversarial", "sys", path, ["policy.steps=20", ("iterations", 3)])
    assert (config.iterations, config.conjunct_coverage) == (3, 0.9)
    assert (config.policy.steps, config.policy.lr) == (20, 0.01)
    assert command_config("adversarial", "sys", path).policy.steps == 30
    assert command_config("adversarial", "sys", None).iterations == 7
    assert command_config("adversarial", "other", None) == AdversarialConfig()
    assert command_config("adversarial", None, None) == AdversarialConfig()
    # a file holding only a policy: section is that section (finetune -c adversarial.yaml)
    path.write_text(yaml.safe_dump({"policy": {"steps": 9}}))
    assert command_config("finetune", "sys", path, section="policy").steps == 9


def test_system_defaults_returns_a_copy_and_refuses_an_unknown_section():
    first = system_defaults("navigation", "adversarial")
    first["iterations"] = -1
    assert system_defaults("navigation", "adversarial")["iterations"] != -1
    with pytest.raises(ConfigError, match="no defaults section 'nonsense'"):
        system_defaults("navigation", "nonsense")
    assert system_defaults("../../etc/passwd", "adversarial") == {}


def test_a_broken_defaults_file_is_one_config_error(tmp_path, monkeypatch):
    system_defaults_module._read.cache_clear()
    bad = tmp_path / "navigation.yaml"
    monkeypatch.setattr(system_defaults_module, "defaults_file", lambda system: bad)
    try:
        bad.write_text("adversarial: {iterations: 2}\nplotting: {}\n")
        with pytest.raises(ConfigError, match="unknown section\\(s\\) plotting; known: adversarial"):
            system_defaults("navigation", "adversarial")
        system_defaults_module._read.cache_clear()
        bad.write_text("adversarial: 3\n")
        with pytest.raises(ConfigError, match="adversarial: expected a mapping of settings, got 3"):
            system_defaults("navigation", "adversarial")
    finally:
        system_defaults_module._read.cache_clear()


def test_learned_dynamics_defaults_fill_the_flags_left_out(fake_defaults):
    from stlgan.train.commands import DynamicsOptions

    fake_defaults({"mujoco-x": {"learned-dynamics": {"refit_every": 2, "real_rollouts": 50}}})
    options = DynamicsOptions(real_rollouts=10).with_defaults("mujoco-x")
    assert (options.refit_every, options.real_rollouts, options.dynamics_epochs) == (2, 10, None)
    assert DynamicsOptions().with_defaults("navigation") == DynamicsOptions()


def test_adversarial_without_c_uses_the_system_defaults_and_records_them(capsys, tmp_path, fake_defaults):
    """`stlgan adversarial DEMOS --env E` with no -c: run.json holds the defaults, under --set and flags."""
    fake_defaults(
        {
            "navigation": {
                "adversarial": {
                    "iterations": 4,
                    "conjunct_coverage": 0.97,
                    "inference": {"epochs": 2, "batch_size": 16, "n_predicates": 6},
                    "policy": {**TINY_POLICY, "steps": 5},
                }
            }
        }
    )
    demos = tmp_path / "nav.npz"
    save_demonstrations(demos, get_system("navigation").expert(8, np.random.default_rng(0)))
    run_dir = tmp_path / "run"
    code, out, err = run(
        capsys, "adversarial", str(demos), "--env", "navigation", "-o", str(run_dir),
        "--set", "policy.steps=2", "--set", "iterations=3", "--iterations", "1", "--json",
    )  # fmt: skip
    assert code == 0, err
    stored = json.loads((run_dir / "run.json").read_text())["config"]
    assert stored["iterations"] == 1  # the flag over --set over the defaults
    assert stored["conjunct_coverage"] == 0.97 and stored["inference"]["n_predicates"] == 6
    assert stored["policy"]["steps"] == 2 and stored["policy"]["batch_size"] == 8
    assert json.loads(out)["iterations"] == 1


def test_the_demo_runs_the_navigation_defaults_at_its_own_sizes():
    from stlgan.pipelines.demo import demo_config

    navigation = command_config("adversarial", "navigation", None)
    quick = demo_config()
    assert (quick.iterations, quick.inference.epochs, quick.policy.steps) == (6, 60, 200)
    # everything else is the navigation defaults
    sized = {"iterations": navigation.iterations, "inference": navigation.inference.to_dict()}
    assert quick.replace(**sized, policy=navigation.policy.to_dict()) == navigation
    assert demo_config(full=True) == navigation
    assert demo_config(overrides=["max_conjuncts=3"]).max_conjuncts == 3

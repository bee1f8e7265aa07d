"""The system registry and the interface every registered system follows."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from stlgan.envs import describe_systems, get_system, list_systems, simulate
from stlgan.envs.base import LearnedDynamicsSystem, MixedDataSystem, System, check_count
from stlgan.errors import SchemaError, StlganError

CASE_STUDIES = ("navigation", "navigation-ood", "driving")


def test_case_studies_are_registered():
    assert set(CASE_STUDIES) <= set(list_systems())


def test_unknown_system_lists_the_known_ones():
    with pytest.raises(StlganError) as info:
        get_system("navigaton")
    message = str(info.value)
    assert "navigaton" in message
    for name in CASE_STUDIES:
        assert name in message


def test_get_system_builds_fresh_instances():
    assert get_system("navigation") is not get_system("navigation")


@pytest.mark.parametrize("name", CASE_STUDIES)
def test_interface_sizes_are_consistent(name, rng):
    system = get_system(name)
    assert isinstance(system, System) and system.name == name
    assert system.state_names == system.agent_state_names + system.env_state_names
    assert system.control_low.shape == system.control_high.shape == (len(system.control_names),)
    assert np.all(system.control_low < system.control_high)
    x0 = system.sample_initial_agent(5, rng)
    env = system.sample_environment(5, rng)
    assert x0.shape == (5, system.n_agent)
    assert env.shape == (5, system.horizon + 1, system.n_env)
    controls = torch.as_tensor(
        rng.uniform(system.control_low, system.control_high, (5, system.horizon, system.n_controls))
    )
    traj = simulate(system, torch.as_tensor(x0), controls)
    assert traj.shape == (5, system.horizon + 1, system.n_agent)
    assert torch.equal(traj[:, 0], torch.as_tensor(x0))
    feats = system.features(traj, torch.as_tensor(env))
    assert feats.shape == (5, system.horizon + 1, len(system.feature_names))
    assert system.true_formula.signals() <= set(system.feature_names)


def test_describe_systems_is_json_ready():
    import json

    rows = {row["name"]: row for row in describe_systems()}
    assert rows["driving"]["features"] == ["p_eg", "v_eg", "p_ot", "v_ot"]
    assert rows["navigation"]["horizon"] == 24
    json.dumps(list(rows.values()))


def test_simulate_rejects_mismatched_shapes():
    system = get_system("driving")
    with pytest.raises(ValueError, match="controls"):
        simulate(system, torch.zeros(3, 2), torch.zeros(4, 57, 1))


@pytest.mark.parametrize("bad", [0, -3, 2.5, True, "4"])
def test_check_count_rejects_impossible_sizes(bad):
    with pytest.raises(StlganError, match="positive integer"):
        check_count(bad)


def test_env_from_demos_checks_the_system(rng):
    navigation, driving = get_system("navigation"), get_system("driving")
    demos = driving.expert(4, rng)
    np.testing.assert_array_equal(driving.env_from_demos(demos), demos.states[:, :, 2:])
    np.testing.assert_array_equal(driving.agent_initial_from_demos(demos), demos.states[:, 0, :2])
    with pytest.raises(SchemaError, match="expects"):
        navigation.env_from_demos(demos)


def test_optional_capabilities_have_names():
    """Learned dynamics is a kind of system (a subclass); a mixed data set is one method (a protocol)."""
    learned = {name for name in list_systems() if isinstance(get_system(name), LearnedDynamicsSystem)}
    mixed = {name for name in list_systems() if isinstance(get_system(name), MixedDataSystem)}
    assert learned == {"mujoco-pendulum", "mujoco-reacher"}
    assert mixed == {"driving"}

    class Labelled(System):  # a user's own system gains the method's capability without a base class
        def dataset(self, n, rng, progress=None):
            raise NotImplementedError

    assert isinstance(Labelled(), MixedDataSystem) and not isinstance(System(), MixedDataSystem)
    with pytest.raises(NotImplementedError):  # the capability's methods are the subclass's to write
        LearnedDynamicsSystem().simulate_policy(None, 1, 0)

"""A run folder works wherever a policy is taken: ``load_policy``, ``load_policy_for`` and the CLI.

One library function (:func:`stlgan.envs.rollout.load_policy_for`) resolves the path and checks
that the policy fits the system; ``plot --policy``, ``evaluate`` and ``finetune`` all use it.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from stlgan.data import save_demonstrations
from stlgan.envs import get_system
from stlgan.envs.rollout import load_policy_for, policy_input_size
from stlgan.errors import ArtifactError
from stlgan.nn.policy import LSTMPolicy, load_policy, save_policy
from stlgan.runs import write_run
from tests.cli.support import run_main


def _policy(system, seed: int = 0) -> LSTMPolicy:
    torch.manual_seed(seed)
    return LSTMPolicy(
        policy_input_size(system), system.control_low, system.control_high, hidden_size=8, num_layers=1
    )


def _meta(system) -> dict:
    return {"system": system.name, "state_names": list(system.state_names)}


@pytest.fixture
def folders(tmp_path):
    """An adversarial-style run folder (best/policy.pt) and a finetune-style folder (policy.pt)."""
    system = get_system("navigation")
    run = tmp_path / "runs" / "nav"
    save_policy(run / "iter_000" / "policy.pt", _policy(system, 1), _meta(system))
    save_policy(run / "best" / "policy.pt", _policy(system, 2), _meta(system))
    (run / "best" / "formula.stl").write_text("G[0,24] (p_y < 4)\n")
    write_run(run, {"kind": "adversarial", "env": system.name})
    tuned = tmp_path / "finetuned"
    save_policy(tuned / "policy.pt", _policy(system, 3), _meta(system))
    write_run(tuned, {"kind": "finetune", "env": system.name})
    return run, tuned


def _same_weights(a: LSTMPolicy, b: LSTMPolicy) -> bool:
    return all(
        torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values(), strict=True)
    )


def test_load_policy_takes_a_run_folder_or_a_finetune_folder(folders):
    run, tuned = folders
    best, _ = load_policy(run / "best" / "policy.pt")
    from_folder, meta = load_policy(run)
    assert _same_weights(from_folder, best) and meta["system"] == "navigation"
    assert _same_weights(load_policy(tuned)[0], load_policy(tuned / "policy.pt")[0])
    with pytest.raises(ArtifactError, match="no such file or folder"):
        load_policy(run.parent / "missing")


def test_load_policy_for_resolves_and_checks_the_system(folders, tmp_path):
    run, tuned = folders
    policy, meta, resolved = load_policy_for(run, get_system("navigation"))
    assert resolved == run / "best" / "policy.pt" and meta["system"] == "navigation"
    # navigation-ood shares navigation's states: a policy moves between the two
    assert load_policy_for(tuned, get_system("navigation-ood"))[2] == tuned / "policy.pt"
    with pytest.raises(ArtifactError, match=r"a policy for the navigation system .* not usable with driving"):
        load_policy_for(run, get_system("driving"))
    # a policy file that names only its system is judged by that system's states
    driving = get_system("driving")
    save_policy(tmp_path / "old.pt", _policy(driving), {"system": "driving"})
    with pytest.raises(ArtifactError, match="not usable with navigation"):
        load_policy_for(tmp_path / "old.pt", get_system("navigation"))
    save_policy(tmp_path / "alien.pt", _policy(driving), {"system": "no-such-system"})
    with pytest.raises(ArtifactError, match="unknown system 'no-such-system'"):
        load_policy_for(tmp_path / "alien.pt", driving)
    # same states, other sizes: the size check names what the policy reads
    nav = get_system("navigation")
    wrong = LSTMPolicy(policy_input_size(nav) + 1, nav.control_low, nav.control_high, hidden_size=4)
    save_policy(tmp_path / "wide.pt", wrong, _meta(nav))
    with pytest.raises(ArtifactError, match=f"reads {policy_input_size(nav) + 1} inputs"):
        load_policy_for(tmp_path / "wide.pt", nav)
    with pytest.raises(ArtifactError, match="not a run folder with a policy"):
        load_policy_for(tmp_path, nav)


def test_plot_and_evaluate_take_run_folders(capsys, folders, tmp_path):
    pytest.importorskip("matplotlib")
    run, tuned = folders
    demos = tmp_path / "demos.npz"
    save_demonstrations(demos, get_system("navigation").expert(3, np.random.default_rng(0)))
    for source in (run, tuned):
        figure = tmp_path / f"{source.name}.png"
        code, _, err = run_main(
            capsys, "plot", str(demos), "--policy", str(source), "-n", "2", "-o", str(figure)
        )
        assert code == 0, err
        assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        code, out, err = run_main(capsys, "evaluate", str(source), "--env", "navigation", "-n", "4")
        assert code == 0, err
        assert "success" in out
    code, _, err = run_main(
        capsys, "plot", str(demos), "--policy", str(tmp_path / "nope"), "-o", str(tmp_path / "x.png")
    )
    assert code == 2 and "no such file or folder" in err and "Traceback" not in err
    assert not (tmp_path / "x.png").exists()
    driving = tmp_path / "driving.npz"
    save_demonstrations(driving, get_system("driving").expert(4, np.random.default_rng(0)))
    code, _, err = run_main(capsys, "plot", str(driving), "--policy", str(run), "-o", str(tmp_path / "d.png"))
    assert code == 2 and "not usable with driving" in err

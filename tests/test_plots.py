"""Figures (stlgan.plots): what each figure shows, checked on the matplotlib objects it draws."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stlgan.data import Demonstrations, save_demonstrations
from stlgan.envs import get_system
from stlgan.envs.generate import generate_demonstrations
from stlgan.errors import ArtifactError
from stlgan.formula import parse, to_string
from tests.configs import tiny_policy

plots = pytest.importorskip("stlgan.plots")
pytest.importorskip("matplotlib")


@pytest.fixture(scope="module")
def driving_demos():
    """8 driving episodes: 4 expert, 4 negative, both situations (positives first, as `generate` writes)."""
    return generate_demonstrations(get_system("driving"), 8, seed=0)


@pytest.mark.parametrize(
    ("panels", "shape"),
    [(1, (1, 1)), (2, (1, 2)), (3, (1, 3)), (4, (2, 2)), (5, (2, 3)), (6, (2, 3)), (8, (2, 4))],
)
def test_grid_shape_leaves_the_fewest_empty_panels(panels, shape):
    assert plots.grid_shape(panels) == shape


def test_all_episodes_draws_both_classes_in_every_situation(driving_demos):
    system = get_system("driving")
    situations = system.situations(system.env_from_demos(driving_demos))
    rows = plots.select_episodes(driving_demos, 4, situations, "all")
    for name, index in rows.items():
        labels = driving_demos.labels[index]
        available = driving_demos.labels[situations[name]]
        assert set(labels) == set(available) == {1, -1}, name
        assert np.all(situations[name][index])
        assert list(labels) == sorted(labels, reverse=True)  # positives first
    # an odd n: the extra one is a positive; one class short: the other fills in
    labels = np.array([1, 1, 1, 1, -1])
    demos = Demonstrations(np.zeros((5, 3, 1)), ("x",), labels)
    assert list(plots.select_episodes(demos, 3, None, "all")["all"]) == [0, 1, 4]
    assert list(plots.select_episodes(demos, 4, None, "all")["all"]) == [0, 1, 2, 4]
    assert list(plots.select_episodes(demos, 9, None, "all")["all"]) == [0, 1, 2, 3, 4]


def test_upper_bounds_are_the_always_conjuncts_that_cap_the_signal():
    formula = parse(
        "G[0,22] (v_eg > 2.93) & G[0,57] ((v_eg <= 4) & (v_eg > -1)) & G (2*v_eg < 9) "
        "& F[0,5] (v_eg < 1) & (G[0,3] (v_eg < 2) | G[0,3] (p_eg > 1)) & G[1,2] (v_eg + p_eg < 3)"
    )
    bounds = plots.upper_bounds(formula, "v_eg")
    assert [(a, b, u) for a, b, u, _ in bounds] == [(0, 57, 4.0), (0, -1, 4.5)]
    assert bounds[0][3] == "v_eg ≤ 4"
    assert plots.upper_bounds(parse("G[0,9] (v_eg >= 1)"), "v_eg") == []


def test_formula_lines_wrap_between_conjuncts_and_summarise_the_rest():
    formula = parse(" & ".join(f"G[0,{k}] (p_x < {k})" for k in range(1, 41)))
    lines = plots.figure.formula_lines(formula, 60)
    assert len(lines) == plots.MAX_FORMULA_LINES
    assert all(len(line) <= 60 for line in lines)
    shown = " ".join(lines[:-1]).count("□")
    assert lines[-1] == f"… and {40 - shown} more conjuncts"
    short = parse("G[0,3] (p_x < 1) & F[0,2] (p_y > 2)")
    assert plots.figure.formula_lines(short, 200) == [to_string(short, "unicode")]


def _texts(fig):
    return [t.get_text() for t in fig.texts]


def test_driving_figure_has_speed_panels_with_the_formulas_limit(driving_demos):
    limit = parse("G[0,22] (v_eg > 2.9) & G[0,57] ((v_eg <= 4) & (v_eg > -1))")
    fig = plots.demonstrations_figure(
        driving_demos, get_system("driving"), n=2, formula=limit, title="t", summary="s"
    )
    try:
        titles = [ax.get_title() for ax in fig.axes]
        assert titles == [
            "pedestrian: positions",
            "pedestrian: speeds",
            "no pedestrian: positions",
            "no pedestrian: speeds",
        ]
        for speed_ax in fig.axes[1::2]:
            (limit_line,) = speed_ax.collections  # the dashed limit, over the whole episode
            (segment,) = limit_line.get_segments()
            assert np.allclose(segment, [[0.0, 4.0], [57 * 0.2, 4.0]])
            assert speed_ax.get_ylim()[1] > 4.0
            # speeds drawn: the ego's and the other vehicle's of 2 episodes
            assert len(speed_ax.lines) == 4
        assert "t" in _texts(fig) and "s" in _texts(fig)
        assert to_string(limit, "unicode") in _texts(fig)
    finally:
        plots.figure.pyplot().close(fig)
    plain = plots.demonstrations_figure(driving_demos, get_system("driving"), n=2)
    try:
        assert all(not ax.collections for ax in plain.axes) and not plain.texts
    finally:
        plots.figure.pyplot().close(plain)


def test_navigation_figure_fills_its_grid_and_carries_the_formula():
    system = get_system("navigation")
    demos = system.expert(4, np.random.default_rng(3))
    formula = parse("G[0,24] (p_x < 7) & F[0,10] (d_g1 < 0.5)")
    fig = plots.demonstrations_figure(demos, system, n=4, formula=formula, formula_label="learned formula")
    try:
        visible = [ax for ax in fig.axes if ax.get_visible()]
        assert len(fig.axes) == len(visible) == 4  # a 2 × 2 grid, no empty panel
        assert "learned formula:" in _texts(fig)
        assert to_string(formula, "unicode") in _texts(fig)
    finally:
        plots.figure.pyplot().close(fig)


def _write_run(folder, records, *, kind="adversarial", best=None):
    folder.mkdir()
    run = {
        "format": "stlgan.run",
        "kind": kind,
        "env": "navigation",
        "seed": 3,
        "config": {"selection": "dtw"},
    }
    (folder / "run.json").write_text(json.dumps(run))
    # the fields every metrics line has (stlgan.run_records.IterationMetrics), then the test's
    required = {"margin": 0.1, "negatives": 8, "pool": 8, "counterexamples": None, "policy_robustness": 0.2}
    lines = [json.dumps({**required, "seconds": 1.0, **r}) + "\n" for r in records]
    (folder / "metrics.jsonl").write_text("".join(lines))
    if best is not None:
        (folder / "best").mkdir()
        (folder / "best" / "best.json").write_text(json.dumps({"iteration": best, "dtw_score": 0.0}))


RECORDS = [
    {"iteration": 0, "formula": "G[0,5] (p_x < 7)", "learned": "G[0,5] (p_x < 7)", "train_mcr": 0.0,
     "val_mcr": 0.0, "success_rate": 0.25, "policy_satisfaction": 1.0, "dtw_score": -900.0},
    {"iteration": 1, "formula": "F[0,3] (d_o > 1) & (G[0,5] (p_x < 7))", "learned": "F[0,3] (d_o > 1)",
     "train_mcr": 0.1, "val_mcr": 0.2, "success_rate": 0.5, "policy_satisfaction": 0.75, "dtw_score": -500.0},
    {"iteration": 2,
     "formula": "G[1,2] (p_y > 0) & F[0,4] (d_g1 < 1) & F[0,3] (d_o > 1) & G[0,5] (p_x < 7)",
     "learned": "G[1,2] (p_y > 0) & F[0,4] (d_g1 < 1)", "train_mcr": 0.3, "val_mcr": None,
     "success_rate": 0.75, "policy_satisfaction": 0.5, "dtw_score": -600.0},
]  # fmt: skip


def _line(ax, label):
    (line,) = [line for line in ax.lines if line.get_label() == label]
    return line


def test_run_figure_draws_the_per_iteration_curves(tmp_path):
    _write_run(tmp_path / "run", RECORDS, best=1)
    fig = plots.run_figure(tmp_path / "run")
    try:
        success, mcr, size, dtw = fig.axes
        assert list(_line(success, "ground-truth formula").get_ydata()) == [25.0, 50.0, 75.0]
        assert list(_line(success, "its own formula").get_ydata()) == [100.0, 75.0, 50.0]
        assert list(_line(mcr, "train").get_ydata()) == [0.0, 0.1, 0.3]
        assert np.isnan(_line(mcr, "validation").get_ydata()[2])  # missing, not drawn as 0
        assert list(_line(size, "the iteration's formula").get_ydata()) == [1, 2, 4]
        assert list(_line(size, "learned in that iteration").get_ydata()) == [1, 1, 2]
        assert list(_line(dtw, "−Σ DTW to the expert").get_ydata()) == [-900.0, -500.0, -600.0]
        for ax in fig.axes:  # best/ marked in every panel
            assert any(list(line.get_xdata()) == [1, 1] for line in ax.lines)
        assert _line(success, "best/ (iteration 1)")
        texts = _texts(fig)
        assert any("adversarial run on navigation, seed 3, 3 iterations" in t for t in texts)
        assert plots.SELECTION_NOTES["dtw"] in texts
    finally:
        plots.figure.pyplot().close(fig)


def test_run_figure_refuses_what_has_no_curves(tmp_path):
    _write_run(tmp_path / "tuned", [], kind="finetune")
    with pytest.raises(ArtifactError, match="finetune folder has no per-iteration curves"):
        plots.run_figure(tmp_path / "tuned")
    _write_run(tmp_path / "fresh", [])
    with pytest.raises(ArtifactError, match="no complete iteration yet"):
        plots.run_figure(tmp_path / "fresh")


def test_plot_command_draws_a_run_folder(cli, tmp_path):
    _write_run(tmp_path / "run", RECORDS, best=2)
    out = tmp_path / "curves.svg"
    result = cli("plot", str(tmp_path / "run"), "-o", str(out))
    assert result.exit_code == 0, result.stderr
    assert b"<svg" in out.read_bytes()[:500]
    result = cli("plot", str(tmp_path), "-o", str(tmp_path / "x.png"))
    assert result.exit_code == 2 and "a folder without run.json" in result.stderr
    result = cli(
        "plot", str(tmp_path / "run"), "--policy", str(tmp_path / "p.pt"), "-o", str(tmp_path / "x.png")
    )
    assert result.exit_code == 2 and "give a .npz file" in result.stderr
    assert not (tmp_path / "x.png").exists()


def test_plot_command_draws_the_policys_speed_limit(cli, tmp_path, driving_demos):
    """A policy trained for a formula: the plot writes that formula and draws its limit."""
    from stlgan.envs.rollout import policy_input_size
    from stlgan.nn.policy import LSTMPolicy, save_policy

    system = get_system("driving")
    save_demonstrations(tmp_path / "driving.npz", driving_demos)
    policy = LSTMPolicy(policy_input_size(system), system.control_low, system.control_high, hidden_size=4)
    objective = "(G[0,57] (v_eg <= 4))"
    save_policy(tmp_path / "slow.pt", policy, {"system": "driving", "objective": objective})
    out = tmp_path / "driving.svg"
    result = cli("plot", str(tmp_path / "driving.npz"), "--policy", str(tmp_path / "slow.pt"), "-o", str(out))
    assert result.exit_code == 0, result.stderr
    svg = out.read_text()
    assert "the policy's formula" in svg and "v_eg ≤ 4 on [0,57] (formula)" in svg


def test_demo_figure_carries_the_learned_formula_and_the_success_rates(monkeypatch, tmp_path, capsys):
    """`stlgan demo` (tiny sizes): its figure gets 6 episodes, the learned formula and both rates."""
    from stlgan.cli.app import main
    from stlgan.formula import parse_file
    from stlgan.pipelines import demo as demo_pipeline

    tiny = {
        "demos": 6,
        "config": {"iterations": 1, "inference": {"epochs": 2}, "policy": tiny_policy(steps=2)},
    }
    monkeypatch.setattr(demo_pipeline, "DEMO_QUICK", tiny)
    monkeypatch.setattr(demo_pipeline, "DEMO_EVAL_EPISODES", (10, 4))
    drawn = {}
    real = plots.plot_demonstrations

    def spy(*args, **kwargs):
        drawn.update(kwargs)
        return real(*args, **kwargs)

    monkeypatch.setattr(plots, "plot_demonstrations", spy)
    with pytest.raises(SystemExit) as exit_info:
        main(["demo", "-o", str(tmp_path / "demo"), "--json"])
    assert not exit_info.value.code
    summary = json.loads(capsys.readouterr().out)
    assert drawn["n"] == 6
    assert drawn["formula"] == parse_file(str(tmp_path / "demo" / "run" / "best" / "formula.stl"))
    assert drawn["formula_label"] == "learned formula (iteration 0)"
    assert f"learned policy {summary['policy_success_rate']:.1%} (10 fresh episodes)" in drawn["summary"]
    assert f"expert {summary['expert_success_rate']:.1%} (4)" in drawn["summary"]
    assert "6 demonstrations, 1 iteration, seed 0" in drawn["title"]
    assert (tmp_path / "demo" / "navigation.png").read_bytes()[:4] == b"\x89PNG"

"""The adversarial loop on a system with unknown dynamics (paper §5.2, after Liu et al. 2023).

The MuJoCo systems roll policies out through a learned model ``x(t+1) = f̂(x(t), u(t))``
(:class:`stlgan.nn.dynamics.DynamicsModel`). This driver fits the model on the demonstrations,
runs the adversarial loop (:func:`stlgan.train.adversarial.run_adversarial`) through it, and
between rounds runs the current policy in the *real* simulator, adds those transitions to the
model's data and refits it (warm start), so the model learns the states the policy actually
visits, not only the expert's. The loop resumes from its run folder each round, so its usual
guarantees (atomic iterations, best-policy selection by DTW score) hold unchanged.

The run folder gains ``dynamics.pt`` (the final model, an ``stlgan.dynamics`` bundle) and
``dynamics.json`` (the fit metrics of every round).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from stlgan.errors import StlganError


def run_with_learned_dynamics(
    system: Any,
    demos: Any,
    run_dir: str | Path,
    *,
    config: Any = None,
    seed: int = 0,
    rounds: int = 2,
    iterations_per_round: int | None = None,
    real_rollouts: int = 200,
    dynamics_epochs: int = 30,
    data_path: str | None = None,
    progress: Any = None,
) -> dict[str, Any]:
    """Fit the dynamics, then alternate adversarial iterations and refits on real rollouts.

    Args:
        system: a system with ``fit_dynamics`` and ``simulate_policy`` (the MuJoCo systems).
        demos: its demonstrations (with states and actions).
        run_dir: the adversarial run folder to create.
        config: an :class:`~stlgan.train.adversarial.AdversarialConfig` (default settings if None).
        seed: the run's seed.
        rounds: rounds of (adversarial iterations, then a dynamics refit); the last round does
            not refit.
        iterations_per_round: adversarial iterations per round (default: ``config.iterations``).
        real_rollouts: real-simulator episodes of the current policy added after each round.
        dynamics_epochs: epochs of each dynamics fit.
        data_path: the demonstrations file, recorded in the run (see ``run_adversarial``).
        progress: passed to ``run_adversarial``.

    Returns:
        ``run_adversarial``'s result, plus ``"dynamics"``: the fit metrics of every round.
    """
    from stlgan.artifacts import atomic_write_json
    from stlgan.nn.dynamics import Transitions, save_dynamics
    from stlgan.nn.policy import load_policy
    from stlgan.runs import iteration_dir
    from stlgan.train.adversarial import AdversarialConfig, run_adversarial

    if not hasattr(system, "fit_dynamics") or not hasattr(system, "simulate_policy"):
        raise StlganError(f"system {system.name!r} has known dynamics; use the adversarial loop directly")
    if rounds < 1:
        raise StlganError(f"rounds must be a positive integer, got {rounds}")
    config = config or AdversarialConfig()
    per_round = int(iterations_per_round or config.iterations)
    run_path = Path(run_dir)
    fits = [
        {"round": 0, "real_transitions": 0, **system.fit_dynamics(demos, epochs=dynamics_epochs, seed=seed)}
    ]
    extra: Transitions | None = None
    result: dict[str, Any] = {}
    for r in range(rounds):
        result = run_adversarial(
            system,
            demos,
            run_path,
            config=config if r == 0 else None,
            seed=seed,
            resume=r > 0,
            iterations=per_round * (r + 1),
            data_path=data_path,
            progress=progress,
        )
        save_dynamics(run_path / "dynamics.pt", system.dynamics, {"system": system.name, "round": r})
        if r == rounds - 1:
            break
        policy, _ = load_policy(iteration_dir(run_path, result["iterations"] - 1) / "policy.pt")
        episodes, x_ag, _ = system.simulate_policy(policy, real_rollouts, seed=int(seed) * 1000 + r)
        new = Transitions.from_trajectories(x_ag, episodes.actions, episodes.lengths)
        extra = new if extra is None else extra.concat(new)
        metrics = system.fit_dynamics(demos, epochs=dynamics_epochs, seed=seed + r + 1, extra=extra)
        fits.append(
            {
                "round": r + 1,
                "real_transitions": len(extra),
                "policy_reward_mean": float(np.mean(episodes.returns)),
                **metrics,
            }
        )
    atomic_write_json(run_path / "dynamics.json", {"fits": fits})
    return {**result, "dynamics": fits}

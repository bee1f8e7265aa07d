"""The adversarial command as one library call: what ``stlgan adversarial`` does with its options.

The command line only parses and prints; deciding between the plain loop and the
learned-dynamics method, and refusing options that do not fit the system or a resumed run,
happen here, where a Python caller gets the same checks.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stlgan.config import LearnedDynamicsConfig, load_config
from stlgan.data import load_demonstrations
from stlgan.errors import ConfigError
from stlgan.formula import parse
from stlgan.progress import Progress
from stlgan.train.adversarial import AdversarialConfig, run_adversarial
from stlgan.train.learned_dynamics import run_with_learned_dynamics


@dataclass(frozen=True)
class DynamicsOptions:
    """The learned-dynamics options of ``stlgan adversarial`` (None: not given, the defaults of
    :func:`~stlgan.train.learned_dynamics.run_with_learned_dynamics` apply).

    Attributes:
        refit_every: refit the model on the policy's real rollouts every K iterations (a
            divisor of the iterations; default: never, one round).
        real_rollouts, exploration_episodes, selection_episodes, dynamics_epochs: as in
            :class:`~stlgan.config.LearnedDynamicsConfig`.
    """

    refit_every: int | None = None
    real_rollouts: int | None = None
    exploration_episodes: int | None = None
    selection_episodes: int | None = None
    dynamics_epochs: int | None = None

    def given(self) -> list[str]:
        """The options given, as command-line flags (``--refit-every`` ...)."""
        return [
            "--" + f.name.replace("_", "-")
            for f in dataclasses.fields(self)
            if getattr(self, f.name) is not None
        ]

    def settings(self) -> dict[str, int]:
        """The given options other than ``refit_every``, as keyword arguments."""
        return {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(self)
            if f.name != "refit_every" and getattr(self, f.name) is not None
        }


def has_learned_dynamics(system: Any) -> bool:
    """Whether ``system`` rolls out through a learned model (the MuJoCo systems)."""
    return hasattr(system, "fit_dynamics") and hasattr(system, "simulate_policy")


def adversarial(
    system: Any,
    demos_path: str | Path,
    run_dir: str | Path,
    *,
    config: AdversarialConfig | None = None,
    iterations: int | None = None,
    add: list[str] | None = None,
    seed: int = 0,
    resume: bool = False,
    dynamics: DynamicsOptions | None = None,
    device: str = "cpu",
    progress: Progress | None = None,
) -> dict[str, Any]:
    """``stlgan adversarial``: the loop, or on a MuJoCo system the whole learned-dynamics method.

    Args:
        system: the system.
        demos_path: the demonstrations file.
        run_dir: the run folder (new, or with ``resume`` the run to continue).
        config: the loop's config (None: the defaults, or on resume the run's).
        iterations: total iterations (overrides the config's; on resume it may extend a run of
            the plain loop).
        add: rules (formula text) conjoined to the config's.
        seed: the run's seed.
        resume: continue the run in ``run_dir``.
        dynamics: learned-dynamics options (only for systems with learned dynamics, and not on
            resume: a run keeps its own).
        device: ``"cpu"`` or ``"cuda"``.
        progress: receives the loop's progress events.

    Returns:
        :func:`~stlgan.train.adversarial.run_adversarial`'s result (with learned dynamics, also
        ``"dynamics"`` and ``"simulator_selection"``).

    Raises:
        ConfigError: options that do not fit the system or a resumed run.
    """
    dynamics = dynamics or DynamicsOptions()
    learned = has_learned_dynamics(system)
    given = dynamics.given()
    if given and not learned:
        raise ConfigError(
            f"{', '.join(given)}: only for systems with learned dynamics (mujoco-*), not {system.name}"
        )
    if given and resume:
        raise ConfigError(f"{', '.join(given)} on --resume: the run keeps its own settings")
    demos = load_demonstrations(demos_path)
    if config is None and not resume:
        config = AdversarialConfig()
    if add:
        if config is None:
            raise ConfigError("--add on --resume: the run's rules are fixed; start a new run to add rules")
        for text in add:
            parse(text, source="--add")  # refuse a bad formula before anything runs
        config = config.replace(rules=[*config.rules, *add])
    if config is not None and iterations is not None:
        config = config.replace(iterations=iterations)
    if not learned:
        return run_adversarial(
            system, demos, run_dir, config=config, seed=seed, resume=resume, iterations=iterations,
            data_path=str(demos_path), progress=progress, device=device,
        )  # fmt: skip
    if resume and iterations is not None:
        raise ConfigError("--iterations on --resume: a run with learned dynamics keeps its rounds")
    total = None if config is None else config.iterations
    per_round = dynamics.refit_every or total
    if total is not None and per_round is not None and (per_round < 1 or total % per_round):
        raise ConfigError(
            f"--refit-every {dynamics.refit_every}: must be a positive divisor of the {total} iterations"
        )
    settings = None  # on resume: the run's
    if total is not None and per_round is not None:
        settings = load_config(
            {"rounds": total // per_round, "iterations_per_round": per_round, **dynamics.settings()},
            LearnedDynamicsConfig,
            where="learned-dynamics options",
        )
    return run_with_learned_dynamics(
        system, demos, run_dir, config=config, settings=settings, seed=seed, resume=resume,
        data_path=str(demos_path), progress=progress, device=device,
    )  # fmt: skip

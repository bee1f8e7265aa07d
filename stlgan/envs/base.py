"""The system interface every case study (and every user's own system) implements.

A *system* splits its state into the part the policy controls and the part it does not,
``x = (x_ag, x_env)``:

- the **agent** state follows known, differentiable, batched dynamics ``x_ag(t+1) = f(x_ag(t), u(t))``
  (:meth:`System.step`, torch) with the control ``u`` inside the box ``[control_low, control_high]``;
- the **environment** state ``x_env(0..T)`` is a whole trajectory drawn before the episode starts
  (:meth:`System.sample_environment`, numpy) or taken from a demonstrations file
  (:meth:`System.env_from_demos`), as the paper does; the agent cannot change it;
- the **features** ``y(t) = h(x_ag(0..T), x_env(0..T))(t)`` (:meth:`System.features`, torch,
  differentiable) are the named signals formulas talk about.

Shapes are batch-first and time-forward: agent trajectories ``[B, T+1, n_a]``, environment
trajectories ``[B, T+1, n_e]``, controls ``[B, T, m]``, features ``[B, T+1, D]``.

A new system subclasses :class:`System`, sets the class attributes and implements ``step``,
``features``, ``sample_initial_agent``, ``sample_environment`` and ``expert``; see
``docs/systems.md`` for a complete minimal example.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar, Literal, Protocol, runtime_checkable

import numpy as np
import torch

from stlgan.data import Demonstrations
from stlgan.errors import SchemaError, StlganError
from stlgan.formula.ast import Formula
from stlgan.progress import Progress

if TYPE_CHECKING:
    from stlgan.envs.mujoco_expert import Episodes
    from stlgan.nn.dynamics import DynamicsModel, Transitions
    from stlgan.nn.policy import LSTMPolicy

#: The ways :mod:`stlgan.plots` can draw a system's episodes (:attr:`System.figure`).
FigureKind = Literal["features", "plane", "road"]


class System:
    """Base class of a system: dynamics, features, samplers, control box and known formulas.

    Class attributes (set by each subclass):
        name: registry name (``stlgan generate NAME``).
        description: one line for ``stlgan envs``.
        agent_state_names: names of the ``n_a`` agent state components.
        env_state_names: names of the ``n_e`` environment state components.
        feature_names: names of the ``D`` features returned by :meth:`features`.
        control_names: names of the ``m`` control components.
        horizon: ``T``; trajectories have ``T + 1`` samples and ``T`` controls.
        dt: the time step in seconds (documentation and dynamics).
        control_low, control_high: the control box ``U`` as numpy arrays ``[m]``.
        figure: how :mod:`stlgan.plots` draws episodes of the system: ``"features"`` (every
            feature over time, the default), ``"plane"`` (paths in the plane among round goal and
            obstacle regions of radius ``params()["radius"]``) or ``"road"`` (positions and speeds
            over time, with a crosswalk at ``params()["crosswalk"]``).
    """

    name: ClassVar[str] = ""
    description: ClassVar[str] = ""
    agent_state_names: ClassVar[tuple[str, ...]] = ()
    env_state_names: ClassVar[tuple[str, ...]] = ()
    feature_names: ClassVar[tuple[str, ...]] = ()
    control_names: ClassVar[tuple[str, ...]] = ()
    horizon: ClassVar[int] = 0
    dt: ClassVar[float] = 1.0
    figure: ClassVar[FigureKind] = "features"
    control_low: np.ndarray
    control_high: np.ndarray

    # ---------------------------------------------------------------- derived sizes and names
    @property
    def state_names(self) -> tuple[str, ...]:
        """Agent then environment state names: the columns of ``Demonstrations.states``."""
        return tuple(self.agent_state_names) + tuple(self.env_state_names)

    @property
    def policy_input_names(self) -> tuple[str, ...]:
        """What a policy reads at every step (default: the state, agent then environment)."""
        return self.state_names

    def policy_input(self, x_ag: torch.Tensor, x_env: torch.Tensor) -> torch.Tensor:
        """A policy's input ``[..., len(policy_input_names)]`` from states ``[..., n_a]`` and
        ``[..., n_e]`` (default: the two concatenated). A system whose task is about a quantity
        the state holds only implicitly (the reacher's fingertip offset) adds it here, so the
        policy need not learn to compute it."""
        return torch.cat([x_ag, x_env.to(x_ag.dtype)], dim=-1)

    @property
    def n_agent(self) -> int:
        return len(self.agent_state_names)

    @property
    def n_env(self) -> int:
        return len(self.env_state_names)

    @property
    def n_controls(self) -> int:
        return len(self.control_names)

    @property
    def n_features(self) -> int:
        return len(self.feature_names)

    def params(self) -> dict[str, Any]:
        """The system's parameters as JSON-ready values (stored in demonstrations' ``meta``)."""
        return {
            "dt": self.dt,
            "horizon": self.horizon,
            "control_low": [float(v) for v in self.control_low],
            "control_high": [float(v) for v in self.control_high],
        }

    # ---------------------------------------------------------------- to implement
    def step(self, x_ag: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """One step of the agent dynamics ``x_ag(t+1) = f(x_ag(t), u(t))``.

        Args:
            x_ag: agent states ``[B, n_a]``.
            u: controls ``[B, m]``, assumed inside the control box (callers clip or squash).

        Returns:
            The next agent states ``[B, n_a]``, differentiable w.r.t. both inputs.
        """
        raise NotImplementedError

    def features(self, x_ag_traj: torch.Tensor, x_env_traj: torch.Tensor) -> torch.Tensor:
        """The features ``y = h(x)`` along whole trajectories.

        Args:
            x_ag_traj: agent trajectories ``[B, T+1, n_a]``.
            x_env_traj: environment trajectories ``[B, T+1, n_e]``.

        Returns:
            Features ``[B, T+1, D]`` named by :attr:`feature_names`, differentiable w.r.t. both inputs.
        """
        raise NotImplementedError

    def sample_initial_agent(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` initial agent states drawn from ``P0``: ``[n, n_a]`` float64."""
        raise NotImplementedError

    def sample_environment(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` environment trajectories: ``[n, T+1, n_e]`` float64."""
        raise NotImplementedError

    def expert(self, n: int, rng: np.random.Generator, progress: Progress | None = None) -> Demonstrations:
        """``n`` expert demonstrations (labels +1) on fresh initial states and environments.

        Returns:
            A :class:`stlgan.data.Demonstrations` with states, features, actions and ``meta``.
        """
        raise NotImplementedError

    def negatives(self, n: int, rng: np.random.Generator) -> Demonstrations:
        """``n`` plausible undesired trajectories (labels −1) that violate :attr:`true_formula`."""
        raise StlganError(f"system {self.name!r} has no generator of negative demonstrations")

    @property
    def true_formula(self) -> Formula | None:
        """The ground-truth (or expert-rules) formula, or None when unknown."""
        return None

    def situations(self, env_traj: np.ndarray) -> dict[str, np.ndarray] | None:
        """Named boolean masks ``[N]`` that split episodes by situation, or None for one situation."""
        return None

    def heuristic_controls(self, x_ag0: np.ndarray, env_traj: np.ndarray) -> np.ndarray | None:
        """Starting controls ``[B, T, m]`` for the expert's control optimisation
        (:func:`stlgan.envs.experts.optimise_controls`), or None: start from the box centre."""
        return None

    # ---------------------------------------------------------------- shared helpers
    def clip_controls(self, u: torch.Tensor) -> torch.Tensor:
        """``u`` clipped into the control box (elementwise, works for ``[..., m]``)."""
        low = torch.as_tensor(self.control_low, dtype=u.dtype, device=u.device)
        high = torch.as_tensor(self.control_high, dtype=u.dtype, device=u.device)
        return torch.maximum(torch.minimum(u, high), low)

    def env_from_demos(self, demos: Demonstrations) -> np.ndarray:
        """The environment trajectories ``[N, T+1, n_e]`` stored in a demonstrations set.

        Raises:
            SchemaError: the demonstrations have no states, or their state names are not this
                system's.
        """
        return np.asarray(self.states_from_demos(demos)[:, :, self.n_agent :], dtype=np.float64)

    def agent_initial_from_demos(self, demos: Demonstrations) -> np.ndarray:
        """The initial agent states ``[N, n_a]`` stored in a demonstrations set."""
        return np.asarray(self.states_from_demos(demos)[:, 0, : self.n_agent], dtype=np.float64)

    def states_from_demos(self, demos: Demonstrations) -> np.ndarray:
        """The states ``[N, T+1, n_a + n_e]`` stored in a demonstrations set, checked to be this
        system's (names and horizon).

        Raises:
            SchemaError: the demonstrations have no states, or states or horizon of another system.
        """
        states = demos.states
        if states is None or demos.state_names is None:
            raise SchemaError(
                f"the demonstrations carry no states; system {self.name!r} needs states named "
                f"{list(self.state_names)} to take initial states and environments from them"
            )
        if tuple(demos.state_names) != self.state_names:
            raise SchemaError(
                f"the demonstrations' states are {list(demos.state_names)}, but system {self.name!r} "
                f"expects {list(self.state_names)}"
            )
        if demos.horizon != self.horizon:
            raise SchemaError(
                f"the demonstrations have horizon {demos.horizon}, system {self.name!r} has {self.horizon}"
            )
        return states

    def make_demonstrations(
        self,
        x_ag_traj: np.ndarray,
        env_traj: np.ndarray,
        actions: np.ndarray | None,
        labels: np.ndarray,
        meta: dict[str, Any],
    ) -> Demonstrations:
        """Package trajectories of this system as :class:`stlgan.data.Demonstrations`.

        Features are computed with :meth:`features` (float64); ``states`` are ``x_ag`` then
        ``x_env``; ``meta`` gets the system parameters under ``"system"``.
        """
        with torch.no_grad():
            x_ag_t = torch.as_tensor(x_ag_traj, dtype=torch.float64)
            feats = self.features(x_ag_t, torch.as_tensor(env_traj, dtype=torch.float64)).numpy()
        states = np.concatenate([x_ag_traj, env_traj], axis=-1).astype(np.float64)
        return Demonstrations(
            features=feats,
            feature_names=tuple(self.feature_names),
            labels=np.asarray(labels, dtype=np.int64),
            states=states,
            state_names=self.state_names,
            actions=None if actions is None else np.asarray(actions, dtype=np.float64),
            env=self.name,
            meta={"system": self.params(), **meta},
        )

    def __repr__(self) -> str:
        return f"<System {self.name}: T={self.horizon}, features={list(self.feature_names)}>"


# -------------------------------------------------------------------- optional capabilities
class LearnedDynamicsSystem(System):
    """A system whose dynamics are learned and whose policies run in a real simulator (the
    MuJoCo systems, :class:`stlgan.envs.mujoco.MujocoSystem`); test with ``isinstance``.

    :meth:`System.step` runs :attr:`dynamics`, a model fitted on recorded transitions: the
    adversarial loop fits it before training (and may refit it on the policy's real rollouts),
    and policies are judged by what they do in the simulator. A subclass (not a protocol): the
    loop needs everything a :class:`System` has as well.
    """

    #: the fitted model of the agent dynamics, or None before the first fit
    dynamics: DynamicsModel | None = None

    def transitions(self, demos: Demonstrations) -> Transitions:
        """The agent-state transitions recorded in ``demos`` (what the dynamics are fitted on)."""
        raise NotImplementedError

    def fit_dynamics(
        self, demos: Demonstrations, *, epochs: int = 30, seed: int = 0, extra: Transitions | None = None
    ) -> dict[str, float]:
        """Fit (or refine) :attr:`dynamics` on ``demos``' transitions (plus ``extra``); its metrics."""
        raise NotImplementedError

    def simulate_policy(
        self,
        policy: LSTMPolicy,
        n: int,
        seed: int,
        progress: Progress | None = None,
        initial_observations: np.ndarray | None = None,
    ) -> tuple[Episodes, np.ndarray, np.ndarray]:
        """``(episodes, x_ag [n, T+1, n_a], x_env [n, T+1, n_e])`` of ``policy`` in the simulator."""
        raise NotImplementedError

    def evaluate_in_simulator(
        self, policy: LSTMPolicy, n: int, seed: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(rewards [n], features [n, T+1, D], env_traj [n, T+1, n_e])`` in the simulator."""
        raise NotImplementedError

    def observations(self, demos: Demonstrations) -> np.ndarray:
        """The simulator's observations ``[N, T+1, obs_dim]`` behind ``demos``' states."""
        raise NotImplementedError


# A system has this one when it has the method (``isinstance(system, MixedDataSystem)``): a
# user's own system gains it by implementing ``dataset``, with no base class to inherit.


@runtime_checkable
class MixedDataSystem(Protocol):
    """A system whose data set mixes positives and negatives by design (the driving scenario):
    ``stlgan generate -n N`` then means the whole set, not N expert demonstrations."""

    def dataset(self, n: int, rng: np.random.Generator, progress: Progress | None = None) -> Demonstrations:
        """``n`` labelled episodes, split as the system documents."""
        ...


def simulate(system: System, x_ag0: torch.Tensor, controls: torch.Tensor) -> torch.Tensor:
    """Roll the agent dynamics out under a fixed control sequence (differentiable).

    Args:
        system: the system whose :meth:`System.step` is applied.
        x_ag0: initial agent states ``[B, n_a]``.
        controls: controls ``[B, T, m]`` (used as given; clip them first if needed).

    Returns:
        The agent trajectories ``[B, T+1, n_a]``, ``x_ag(0) = x_ag0``.
    """
    if x_ag0.ndim != 2 or controls.ndim != 3 or controls.shape[0] != x_ag0.shape[0]:
        raise ValueError(
            f"simulate expects x_ag0 [B, n_a] and controls [B, T, m]; got {tuple(x_ag0.shape)} "
            f"and {tuple(controls.shape)}"
        )
    states = [x_ag0]
    for t in range(controls.shape[1]):
        states.append(system.step(states[-1], controls[:, t]))
    return torch.stack(states, dim=1)


def check_count(n: int, what: str = "number of demonstrations") -> int:
    """``n`` as an int if it is a positive count, else a clear :class:`StlganError`."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise StlganError(f"the {what} must be a positive integer, got {n!r}")
    return int(n)

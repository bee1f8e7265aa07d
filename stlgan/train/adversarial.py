"""The generative adversarial loop of paper §4.3: infer a formula, train a policy, repeat.

Iteration ``k`` (0-based):

1. **Negatives.** Iteration 0 starts the negative pool with the data's negatives, or — when the
   data has only positives — with rollouts of the uniformly random policy.
2. **Inference.** Train TLINet on the positives against an equal-size sample of the negative pool;
   decode its formula. By default (``accumulate_formulas``) the earlier iterations' formulas are
   frozen rules of the model, TLINet starts from its search initialisation, and the sample puts
   first the counterexamples — negatives the frozen part still accepts. The paper's loop
   (``accumulate_formulas: false``) warm-starts TLINet from iteration ``k−1`` on a random sample.
   With ``minimize_formula`` (the default) the new conjuncts and the earlier kept ones are then
   minimised against the positives and the whole pool (:meth:`AdversarialLoop.minimized`): what
   rejects nothing the others do not goes, within ``max_conjuncts`` if set; the minimised formula
   ∧ the rules is the iteration's formula, and only its conjuncts are frozen next.
3. **Policy.** Train the policy (warm-started) to maximise the decoded formula's robustness
   (``policy_objective: formula``, the default) or the network's ∧ any rules (``network``).
4. **Score.** Roll the policy out from every expert demonstration's initial state against its
   environment trajectory and score it by ``r(π) = −Σ_i DTW(x^{i,π}, x^i)``; also record the
   success rate against the system's true formula when it has one.
5. **Grow the pool.** Roll the policy out from fresh starts and add the rollouts as negatives.

``best/`` is the last iteration (``selection: last``, the default: the specification only
tightens) or the one with the highest DTW score (``dtw``, the paper's).

The run folder (:mod:`stlgan.runs`) keeps every iteration's formula, model, policy and rollouts;
the metrics line of an iteration is written last and marks it complete, so an interrupted run
resumes from the last complete iteration. Each iteration draws its randomness from
``(seed, iteration)`` alone and reloads its warm starts from disk, so a resumed run reproduces an
uninterrupted one with the same seed exactly (on the CPU).
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from stlgan import runs
from stlgan.config import AdversarialConfig, load_config
from stlgan.config._base import Override
from stlgan.config.defaults import command_config
from stlgan.data import Demonstrations
from stlgan.envs.base import System
from stlgan.errors import ArtifactError, ConfigError, SchemaError
from stlgan.progress import Progress
from stlgan.runs import RunFolder
from stlgan.train.loop import SELECTION_KEYS as LOOP_SELECTION_KEYS
from stlgan.train.loop import AdversarialLoop, LoopCallback, Selection
from stlgan.train.seeds import Seeds, derived_seed

__all__ = [
    "AdversarialConfig",
    "AdversarialLoop",
    "LoopCallback",
    "Selection",
    "derived_seed",
    "load_adversarial_config",
    "run_adversarial",
]

RUN_KIND = "adversarial"
#: which record field each selection maximises
SELECTION_KEYS = LOOP_SELECTION_KEYS


def load_adversarial_config(
    path: str | Path | None, overrides: Iterable[Override] = (), *, system: str | None = None
) -> AdversarialConfig:
    """Read an adversarial config YAML file with dotted overrides (:func:`stlgan.config.load_config`).

    ``system``: a system name whose shipped defaults are the base layer under the file
    (:func:`stlgan.config.defaults.command_config`); None: the model's own defaults only.
    """
    if system is None:
        return load_config(path, AdversarialConfig, overrides)
    return command_config("adversarial", system, path, overrides, model=AdversarialConfig)


# ----------------------------------------------------------------------------- the entry point
def run_adversarial(
    system: System,
    demos: Demonstrations,
    run_dir: str | Path,
    *,
    config: AdversarialConfig | None = None,
    seed: int = 0,
    resume: bool = False,
    iterations: int | None = None,
    data_path: str | None = None,
    progress: Progress | None = None,
    device: str = "cpu",
    run_info: dict[str, Any] | None = None,
    callbacks: Sequence[LoopCallback] = (),
    selection: Selection | None = None,
) -> dict[str, Any]:
    """Run (or resume) the adversarial loop, writing everything to ``run_dir``.

    The folder is locked for the whole run (:class:`~stlgan.runs.RunFolder`); a second process
    on it is refused.

    Args:
        system: the system the demonstrations come from.
        demos: :class:`stlgan.data.Demonstrations` with states (positives; negatives optional).
        run_dir: the run folder; must not hold a run unless ``resume``.
        config: loop settings (on resume: must equal the run's, or be None to reuse them). It is
            never changed; ``iterations`` overrides its ``iterations``.
        seed: the run's seed (on resume: taken from the run).
        resume: continue the run in ``run_dir`` from its last complete iteration.
        iterations: total iterations (overrides the config; on resume it may extend the run).
        data_path: the demonstrations file, recorded with its SHA-256 in ``run.json`` (on resume
            the hash must match).
        progress: called with a :class:`~stlgan.progress.ProgressEvent` as the work advances.
        device: ``"cpu"`` or ``"cuda"``: where TLINet and the policy train (as ``infer`` and
            ``train-policy`` do).
        run_info: more keys for ``run.json``; on resume the run's keys are kept and these
            update them.
        callbacks: :class:`LoopCallback` hooks (learned-dynamics refits, ...).
        selection: the final choice of ``best/`` (default: the config's ``selection``).

    Returns:
        :meth:`AdversarialLoop.run`'s result.

    Raises:
        ArtifactError: ``run_dir`` already holds a run (without ``resume``), is not a run or a
            tampered one (with ``resume``), is in use by another process, its data or config
            differ from the ones given, or a write failed (the run then resumes).
        SchemaError: the demonstrations have no positives or no states, or are of another system.
    """
    positives = demos.positives()
    if int(positives.features.shape[0]) == 0:
        raise SchemaError("the adversarial loop needs positive demonstrations; the file has none")
    if tuple(demos.feature_names) != tuple(system.feature_names):
        raise SchemaError(
            f"the demonstrations' features are {list(demos.feature_names)}, the {system.name} system's "
            f"are {list(system.feature_names)}"
        )
    data_hash = runs.file_sha256(data_path) if data_path is not None else None
    run_path = Path(run_dir)
    folder = RunFolder.resume(run_path, RUN_KIND) if resume else RunFolder.create(run_path)
    with folder:
        try:
            config, seeds, total, info = _settle_run(
                folder,
                system,
                config,
                seed,
                iterations,
                data_path,
                data_hash,
                int(positives.features.shape[0]),
            )
            loop = AdversarialLoop(
                system,
                demos,
                folder,
                config,
                seeds=seeds,
                iterations=total,
                device=device,
                progress=progress,
                callbacks=callbacks,
                selection=selection,
            )
        except BaseException:
            folder.discard_if_unused()
            raise
        hint = f"the complete iterations are kept: continue with --resume -o {run_path}"
        try:
            with runs.writing(run_path, hint):
                loop.start({**info, **(run_info or {}), **{k: v for k, v in info.items() if k in _FIXED}})
                return loop.run()
        except BaseException:
            folder.discard_if_unused()  # a new run that stopped before its run.json: no folder left
            raise


def _settle_run(
    folder: RunFolder,
    system: System,
    config: AdversarialConfig | None,
    seed: int,
    iterations: int | None,
    data_path: str | None,
    data_hash: str | None,
    n_pos: int,
) -> tuple[AdversarialConfig, Seeds, int, dict[str, Any]]:
    """The run's config, seeds, total iterations and ``run.json`` fields (checked on resume)."""
    info = {k: v for k, v in folder.info.items() if k != "format"}
    if info:  # resuming
        source = f"{folder.path / runs.RUN_FILE}"
        if info["env"] != system.name:
            raise ArtifactError(f"{folder.path}: this run is for the {info['env']} system, not {system.name}")
        stored_hash = (info.get("data") or {}).get("sha256")
        if data_hash is not None and stored_hash not in (None, data_hash):
            raise ArtifactError(f"{folder.path}: the run was trained on other data than {data_path}")
        try:
            stored = AdversarialConfig.from_dict(info["config"], where=f"{source}: field 'config'")
        except ConfigError as exc:  # a tampered run.json is a damaged file, named as such
            message = str(exc) if source in str(exc) else f"{source}: field 'config': {exc}"
            raise ArtifactError(message) from None
        if config is not None and config.to_dict() != {**stored.to_dict(), "iterations": config.iterations}:
            raise ConfigError(
                f"{folder.path}: the config differs from the run's; resume without -c to reuse it"
            )
        config, seed = stored, int(info["seed"])
    config = config or AdversarialConfig()
    if iterations is not None:  # a validated copy: the caller's config is never changed
        config = config.replace(iterations=iterations)
    total = config.iterations
    seeds = Seeds(seed)
    data = info.get("data") or {"path": data_path, "sha256": data_hash, "positives": n_pos}
    fields = {
        **info,
        "kind": RUN_KIND,
        "env": system.name,
        "seed": seed,
        "config": {**config.to_dict(), "iterations": total},
        "data": data,
        "created": info.get("created") or time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    return config, seeds, total, fields


#: ``run.json`` fields the loop owns (a caller's ``run_info`` cannot replace them)
_FIXED = ("kind", "env", "seed", "config", "data", "created")

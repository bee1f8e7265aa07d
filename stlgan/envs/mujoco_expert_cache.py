"""A verified cache of the MuJoCo systems' PPO experts (:mod:`stlgan.envs.mujoco_expert`).

Safety of the cache: stable-baselines3's own ``.zip`` files contain pickles, which would run code
on load, so the cache holds stlgan bundles only (:meth:`PPOExpert.save`), each next to a JSON
manifest recording the bundle's SHA-256. On load the checksum is verified first; a missing
manifest, a checksum mismatch or a damaged bundle is refused with an
:class:`~stlgan.errors.ArtifactError` that says to retrain (``stlgan generate ... --retrain``).

Cache layout (default ``$STLGAN_CACHE/experts`` or ``~/.cache/stlgan/experts``)::

    <cache>/<system>.pt     the expert bundle (kind "stlgan.ppo-expert")
    <cache>/<system>.json   manifest: sha256, gym id, training steps, seed, evaluation return
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from stlgan.artifacts import atomic_write_json
from stlgan.envs._gym import gym_id
from stlgan.envs.mujoco_expert import EXPERT_KIND, PPOExpert, expert_episodes, train_expert
from stlgan.errors import ArtifactError, StlganError
from stlgan.progress import Progress


def default_cache_dir() -> Path:
    """``$STLGAN_CACHE/experts`` if set, else ``~/.cache/stlgan/experts``."""
    root = os.environ.get("STLGAN_CACHE")
    base = Path(root) if root else Path.home() / ".cache" / "stlgan"
    return base / "experts"


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def cache_paths(system_name: str, cache_dir: str | os.PathLike[str] | None = None) -> tuple[Path, Path]:
    """``(bundle, manifest)`` paths of ``system_name``'s expert in ``cache_dir``."""
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    return folder / f"{system_name}.pt", folder / f"{system_name}.json"


def store_expert(expert: PPOExpert, cache_dir: str | os.PathLike[str] | None = None) -> Path:
    """Write ``expert`` into the cache with a manifest recording its SHA-256; returns the bundle path."""
    bundle, manifest = cache_paths(expert.system_name, cache_dir)
    expert.save(bundle)
    atomic_write_json(
        manifest,
        {
            "format": EXPERT_KIND,
            "system": expert.system_name,
            "gym_id": gym_id(expert.system_name),
            "sha256": _sha256(bundle),
            **expert.info,
        },
    )
    return bundle


def load_cached_expert(system_name: str, cache_dir: str | os.PathLike[str] | None = None) -> PPOExpert | None:
    """The cached expert of ``system_name``, or None when the cache has none.

    Raises:
        ArtifactError: the cache holds an expert that is not verifiably one stlgan wrote (no
            manifest, checksum mismatch, damaged bundle); the message says to retrain.
    """
    bundle, manifest = cache_paths(system_name, cache_dir)
    if not bundle.exists() and not manifest.exists():
        return None
    retrain = f"rerun with --retrain to train a new expert (stlgan generate {system_name} --retrain)"
    if not bundle.is_file() or not manifest.is_file():
        raise ArtifactError(
            f"{bundle.parent}: incomplete expert cache for {system_name} (bundle and manifest "
            f"must both exist); {retrain}"
        )
    try:
        recorded = json.loads(manifest.read_text(encoding="utf-8"))
        expected = recorded["sha256"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ArtifactError(f"{manifest}: unreadable expert manifest ({exc}); {retrain}") from None
    if _sha256(bundle) != expected:
        raise ArtifactError(
            f"{bundle}: corrupt expert (its SHA-256 does not match {manifest.name}); {retrain}"
        )
    try:
        expert = PPOExpert.load(bundle)
    except ArtifactError as exc:
        raise ArtifactError(f"{exc}; {retrain}") from None
    if expert.system_name != system_name:
        raise ArtifactError(
            f"{bundle}: holds an expert for {expert.system_name}, not {system_name}; {retrain}"
        )
    expert.info = {**expert.info, **{k: v for k, v in recorded.items() if k not in ("sha256", "format")}}
    return expert


def get_expert(
    system_name: str,
    *,
    cache_dir: str | os.PathLike[str] | None = None,
    retrain: bool = False,
    timesteps: int | None = None,
    seed: int = 0,
    progress: Progress | None = None,
    train_more: int | None = None,
) -> tuple[PPOExpert, bool]:
    """Load the cached expert, or train (and cache) one when there is none or ``retrain`` is set.

    ``train_more`` continues training the cached expert (or the new one, with ``retrain``) for
    that many more steps and replaces it in the cache.

    Returns:
        ``(expert, trained)``: ``trained`` tells whether PPO ran now.

    Raises:
        ArtifactError: the cached expert is corrupt and ``retrain`` is not set.
    """
    if train_more is not None and train_more < 1:
        raise StlganError(f"--train-more must be a positive number of steps, got {train_more}")
    cached = None if retrain else load_cached_expert(system_name, cache_dir)
    if cached is not None and train_more is None:
        return cached, False
    if cached is None:
        cached = train_expert(system_name, timesteps=timesteps, seed=seed, progress=progress)
        if train_more is None:
            return _evaluated_and_stored(cached, seed, cache_dir), True
    expert = train_expert(
        system_name, timesteps=train_more, seed=seed + 1, progress=progress, start_from=cached
    )
    return _evaluated_and_stored(expert, seed, cache_dir), True


def _evaluated_and_stored(
    expert: PPOExpert, seed: int, cache_dir: str | os.PathLike[str] | None
) -> PPOExpert:
    """Record a 20-episode evaluation return in ``expert.info`` and write it into the cache."""
    evaluation = expert_episodes(expert, 20, 50, seed=10_000 + seed)
    expert.info["eval_return_mean"] = float(evaluation.returns.mean())
    store_expert(expert, cache_dir)
    return expert

"""The sweep file and its trials: what each (setting, seed) runs, and where it writes."""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from stlgan.config import (
    AdversarialConfig,
    ConfigModel,
    PolicyConfig,
    TLINetSettings,
    load_config,
    parse_override,
    read_yaml_mapping,
)
from stlgan.config.defaults import command_config
from stlgan.errors import StlganError

Command = Literal["adversarial", "infer", "train-policy", "finetune"]
COMMANDS: tuple[str, ...] = ("adversarial", "infer", "train-policy", "finetune")
SPEC_KEYS = ("command", "data", "env", "config", "seeds", "grid", "set", "options", "after")
DEFAULT_SEEDS = 6
RESUMABLE = ("adversarial",)
OUTPUT_FILE = {"infer": "model.pt", "train-policy": "policy.pt"}  # the others write a run folder
_SLUG_UNSAFE = re.compile(r"[^A-Za-z0-9._=+-]+")
_MAX_SLUG = 80


class SweepError(StlganError):
    """A sweep file, folder or engine problem (exit 2)."""


# --------------------------------------------------------------------------------------------
# The sweep file


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep file. Paths are absolute (resolved against the file's folder)."""

    command: Command
    data: Path | None
    env: str | None
    config: Path | None
    seeds: tuple[int, ...]
    grid: tuple[tuple[str, tuple[Any, ...]], ...]
    fixed: tuple[tuple[str, Any], ...]
    options: tuple[tuple[str, Any], ...]
    after: tuple[tuple[str, tuple[str, ...]], ...]
    folder: Path  # the sweep file's folder: every trial runs there


def load_sweep(
    path: str | os.PathLike[str], *, seeds: str | None = None, overrides: Sequence[str] = ()
) -> SweepSpec:
    """Read and check a sweep file; ``seeds`` and ``overrides`` (``key=value``) come from the CLI.

    Raises:
        SweepError: unreadable file, unknown key, wrong type, unknown command, bad seeds, or a
            data/config path that does not exist.
    """
    file = Path(path)
    try:
        raw = yaml.safe_load(file.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SweepError(f"{file}: no such sweep file") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError, RecursionError) as exc:
        raise SweepError(f"{file}: not a readable YAML sweep file ({first_line(exc)})") from None
    if not isinstance(raw, dict):
        raise SweepError(f"{file}: a sweep file is a mapping with keys {', '.join(SPEC_KEYS)}")
    unknown = sorted(set(raw) - set(SPEC_KEYS))
    if unknown:
        raise SweepError(
            f"{file}: unknown key(s) {', '.join(map(str, unknown))}; known: {', '.join(SPEC_KEYS)}"
        )
    folder = file.resolve().parent
    command = raw.get("command")
    if command not in COMMANDS:
        raise SweepError(f"{file}: command: must be one of {', '.join(COMMANDS)}, got {command!r}")
    grid = _mapping(raw.get("grid"), file, "grid")
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise SweepError(f"{file}: grid.{key}: must be a non-empty list of values, got {values!r}")
    fixed = dict(_mapping(raw.get("set"), file, "set"))
    for item in overrides:
        key, value = parse_override(item)
        fixed[key] = value
    after = _mapping(raw.get("after"), file, "after")
    for name, argv in after.items():
        if not (isinstance(argv, list) and argv and all(isinstance(a, str | int | float) for a in argv)):
            raise SweepError(f"{file}: after.{name}: must be a command line as a list of strings")
    spec = SweepSpec(
        command=command,
        data=_existing(raw.get("data"), folder, file, "data"),
        env=_optional_str(raw.get("env"), file, "env"),
        config=_existing(raw.get("config"), folder, file, "config"),
        seeds=parse_seeds(
            seeds if seeds is not None else raw.get("seeds", DEFAULT_SEEDS), where=f"{file}: seeds"
        ),
        grid=tuple((str(k), tuple(v)) for k, v in grid.items()),
        fixed=tuple((str(k), v) for k, v in fixed.items()),
        options=tuple((str(k), v) for k, v in _mapping(raw.get("options"), file, "options").items()),
        after=tuple((str(k), tuple(str(a) for a in v)) for k, v in after.items()),
        folder=folder,
    )
    if spec.data is None:
        raise SweepError(
            f"{file}: data: the {command} command needs data (a demonstrations file or run folder)"
        )
    if command in ("adversarial", "train-policy", "finetune") and spec.env is None:
        raise SweepError(f"{file}: env: the {command} command needs a system name")
    return spec


def parse_seeds(value: Any, *, where: str = "seeds") -> tuple[int, ...]:
    """``6`` → 0..5; ``[0, 3]``; ``"0-5"``; ``"0,2,4"``. Seeds are distinct integers ≥ 0."""
    seeds: list[int]
    if isinstance(value, bool):
        raise SweepError(f"{where}: expected a count, a list or a range like 0-5, got {value!r}")
    if isinstance(value, int):
        if value < 1:
            raise SweepError(f"{where}: a count of seeds must be ≥ 1, got {value}")
        seeds = list(range(value))
    elif (
        isinstance(value, list)
        and value
        and all(isinstance(s, int) and not isinstance(s, bool) for s in value)
    ):
        seeds = list(value)
    elif isinstance(value, str) and re.fullmatch(r"\s*\d+\s*-\s*\d+\s*", value):
        low, high = (int(part) for part in value.split("-"))
        if high < low:
            raise SweepError(f"{where}: the range {value!r} is empty")
        seeds = list(range(low, high + 1))
    elif isinstance(value, str) and re.fullmatch(r"\s*\d+\s*(,\s*\d+\s*)*", value):
        seeds = [int(part) for part in value.split(",")]
    else:
        raise SweepError(f"{where}: expected a count, a list or a range like 0-5, got {value!r}")
    if any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise SweepError(f"{where}: seeds must be distinct integers ≥ 0, got {seeds}")
    return tuple(seeds)


def _mapping(value: Any, file: Path, key: str) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise SweepError(f"{file}: {key}: must be a mapping, got {type(value).__name__}")
    return value


def _optional_str(value: Any, file: Path, key: str) -> str | None:
    if value is None or isinstance(value, str):
        return value
    raise SweepError(f"{file}: {key}: must be a string, got {value!r}")


def _existing(value: Any, folder: Path, file: Path, key: str) -> Path | None:
    if value is None:
        return None
    if not isinstance(value, str):
        raise SweepError(f"{file}: {key}: must be a path, got {value!r}")
    path = (folder / value).resolve()
    if not path.exists():
        raise SweepError(f"{file}: {key}: {path} does not exist")
    return path


# --------------------------------------------------------------------------------------------
# Trials


@dataclass(frozen=True)
class Trial:
    """One (setting, seed) of a sweep: what it runs and where it writes."""

    id: str
    setting: tuple[tuple[str, Any], ...]
    seed: int
    config: dict[str, Any]
    argv: tuple[str, ...]  # the stlgan command line, without --resume
    run_dir: Path
    config_path: Path
    record_path: Path
    after: tuple[tuple[str, tuple[str, ...]], ...] = field(default=())
    folder: Path | None = None  # the sweep file's folder: the command and follow-ups run there
    effective: dict[str, Any] | None = None  # the config the command will run with, every key

    @property
    def label(self) -> str:
        return setting_label(self.setting)

    @property
    def fingerprint(self) -> str:
        """Identifies what the trial's command computes: its effective config and its command line.

        The effective config is the command's own model filled in (every default spelled out),
        so a sweep file that writes a default out and one that leaves it to the command plan the
        same trial, and a trial whose defaults changed underneath it is a new one. The
        follow-ups are not part of it: adding or changing one re-runs the follow-ups of a
        finished trial, never its command (:func:`stlgan.sweep.engine.run_sweep`).
        """
        config = self.config if self.effective is None else self.effective
        text = json.dumps({"config": config, "argv": self.argv}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def follow_up(self, template: Sequence[str]) -> list[str]:
        """A follow-up's command line: ``{run}``, ``{seed}`` and ``{id}`` filled in."""
        return [part.format(run=self.run_dir, seed=self.seed, id=self.id) for part in template]


def setting_label(setting: Sequence[tuple[str, Any]]) -> str:
    """``policy.steps=200, conjunct_coverage=null`` (``base`` for an empty grid)."""
    return ", ".join(f"{key}={_yaml_scalar(value)}" for key, value in setting) or "base"


def plan_trials(spec: SweepSpec, sweep_dir: str | os.PathLike[str]) -> list[Trial]:
    """Every (setting, seed) of ``spec``, settings in grid order, seeds inner."""
    root = Path(sweep_dir).resolve()
    base = _base_config(spec)
    keys = [key for key, _ in spec.grid]
    trials: list[Trial] = []
    for values in itertools.product(*(values for _, values in spec.grid)):
        setting = tuple(zip(keys, values, strict=True))
        config = _apply(base, [*spec.fixed, *setting])
        effective = _validate(spec.command, spec.env, config, setting_label(setting))
        slug = _slug(setting)
        for seed in spec.seeds:
            trial_id = f"{slug}-seed{seed}"
            run_dir = root / trial_id
            config_path = root / "trials" / f"{trial_id}.yaml"
            trials.append(
                Trial(
                    id=trial_id,
                    setting=setting,
                    seed=seed,
                    config=config,
                    argv=_command_line(spec, config_path, run_dir, seed),
                    run_dir=run_dir,
                    config_path=config_path,
                    record_path=root / "trials" / f"{trial_id}.json",
                    after=spec.after,
                    folder=spec.folder,
                    effective=effective,
                )
            )
    return trials


def _base_config(spec: SweepSpec) -> dict[str, Any]:
    if spec.config is None:
        return {}
    loaded = read_yaml_mapping(spec.config)  # the config layer's reader: safe, size- and depth-capped
    if not isinstance(loaded, dict):
        raise SweepError(f"{spec.config}: a config is a mapping of keys, got {type(loaded).__name__}")
    return loaded


def _validate(command: str, env: str | None, config: dict[str, Any], label: str) -> dict[str, Any]:
    """Check a setting's config with the command's own model before any trial runs.

    Returns:
        the effective config: the model's every field, as the command will run with it — the
        system's shipped defaults (:mod:`stlgan.config.defaults`) under the setting's config.

    Raises:
        ConfigError: the command would refuse it (an unknown key, a wrong type); the message
            names the setting and the field path.
    """
    where = f"setting {label}"
    model: ConfigModel
    if command == "adversarial":
        model = command_config(command, env, config, model=AdversarialConfig, where=where)
    elif command == "infer":
        model = load_config(config, TLINetSettings, where=where)
    else:  # train-policy, finetune: a policy config, or an adversarial config's policy: section
        model = command_config(command, env, config, model=PolicyConfig, where=where, section="policy")
    return model.to_dict()


def _apply(config: Mapping[str, Any], overrides: Sequence[tuple[str, Any]]) -> dict[str, Any]:
    """A copy of ``config`` with each dotted ``key=value`` set (``policy.steps`` → config[policy][steps])."""
    result = json.loads(json.dumps(config))  # a deep copy of plain YAML data
    for dotted, value in overrides:
        node = result
        *parents, leaf = dotted.split(".")
        for part in parents:
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise SweepError(f"{dotted}: {part} is not a section of the config (it is {child!r})")
            node = child
        node[leaf] = value
    return result


def _command_line(spec: SweepSpec, config_path: Path, run_dir: Path, seed: int) -> tuple[str, ...]:
    output = run_dir / OUTPUT_FILE[spec.command] if spec.command in OUTPUT_FILE else run_dir
    argv: list[str] = [spec.command]
    if spec.command == "train-policy":
        argv += ["--data", str(spec.data)]
    else:
        argv.append(str(spec.data))
    if spec.env is not None:
        argv += ["--env", spec.env]
    argv += ["-c", str(config_path), "--seed", str(seed), "-o", str(output), "--json"]
    for name, value in spec.options:
        flag = f"--{name.replace('_', '-')}"
        for item in value if isinstance(value, list) else [value]:
            if item is True:
                argv.append(flag)
            elif item not in (False, None):
                argv += [flag, str(item)]
    return tuple(argv)


def _slug(setting: Sequence[tuple[str, Any]]) -> str:
    if not setting:
        return "base"
    text = "_".join(f"{key}={_yaml_scalar(value)}" for key, value in setting)
    slug = _SLUG_UNSAFE.sub("-", text).strip("-.")
    if len(slug) > _MAX_SLUG or not slug:
        slug = "setting-" + hashlib.sha256(text.encode()).hexdigest()[:10]
    return slug


def _yaml_scalar(value: Any) -> str:
    return json.dumps(value) if isinstance(value, list | dict) else yaml.safe_dump(value).split("\n")[0]


def first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0][:200] if text else type(exc).__name__

"""Grid files: the YAML schema, its strict validation, and the planned agents and trainings."""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from rta_ablation.envs.registration import ENV_CHOICES, ENV_IDS, UnknownEnvError, env_name
from rta_ablation.envs.variants import TASK_VARIANTS
from rta_ablation.rta import RTAConfigError, available_filters, check_filter
from rta_ablation.training.config import (
    MAX_SEED,
    OMITTED_WHEN_EMPTY,
    RunConfig,
    TrainingConfigError,
    identity_dict,
    to_dict,
)
from rta_ablation.training.configurations import CONFIGURATIONS
from rta_ablation.training.run import RunSpec, resolve_config
from rta_ablation.user_code import REFERENCE_FORM, UserCodeError, import_modules

ALGOS = ("ppo", "sac")
NO_RTA = "none"


class GridError(ValueError):
    """A grid file is missing, malformed, or names an unknown key or value."""


@dataclass(frozen=True)
class GridBlock:
    """One product of axes; a grid is the union of its blocks.

    Attributes:
        env: env short names, registered Gymnasium ids or references `package.module:attr`
            to env factories.
        algo: algorithms.
        rta: RTA filter names or references to filter factories (`none` for runs without
            any RTA).
        config: training configurations.
        seeds: training seeds; None means the grid's.
        overrides: dotted-key changes for the runs of this block (after the grid's).
        preset: hyperparameter preset of this block's runs; None means the grid's.
    """

    env: tuple[str, ...]
    algo: tuple[str, ...]
    rta: tuple[str, ...]
    config: tuple[str, ...]
    seeds: tuple[int, ...] | None = None
    overrides: Mapping[str, Any] = field(default_factory=dict)
    preset: str | None = None


@dataclass(frozen=True)
class GridSpec:
    """A grid file.

    Attributes:
        name: the grid's name (default results folder `results/<name>`).
        seeds: training seeds of every block that names none.
        blocks: the sub-grids.
        preset: hyperparameter preset of every run (`sb3`, `spinup` or a YAML path).
        rta_profile: filter design profile (`paper` or `act3`).
        task_variant: named env parameters of every run (`literal` or `act3`; see
            `rta_ablation.envs.TASK_VARIANTS`); a block can change it in its `overrides`.
        overrides: dotted-key changes for every run (e.g. `total_timesteps`,
            `evaluation.every`); none means the preset's paper budgets.
        results_dir: where results go; None means `results/<name>`.
        imports: modules imported before the rest of the file is checked (they can register
            envs and filters); every run records them.
    """

    name: str
    seeds: tuple[int, ...]
    blocks: tuple[GridBlock, ...]
    preset: str = "sb3"
    rta_profile: str = "paper"
    task_variant: str = "literal"
    overrides: Mapping[str, Any] = field(default_factory=dict)
    results_dir: str | None = None
    imports: tuple[str, ...] = field(default=(), metadata={OMITTED_WHEN_EMPTY: True})


@dataclass(frozen=True)
class Agent:
    """One planned agent of the grid: a fully resolved run config and its identity.

    Attributes:
        config: the resolved config (what `config.yaml` of its run folder holds).
        run_id: stable hash of `config` without its execution-only keys (`identity_dict`).
        training_id: stable hash of what its training depends on; agents whose
            configuration trains without the RTA share it across RTAs.
        folder: run folder name (readable name plus `run_id`).
        block: index of the first grid block that names the agent.
    """

    config: RunConfig
    run_id: str
    training_id: str
    folder: str
    block: int = 0


@dataclass(frozen=True)
class Training:
    """One training of the grid and the agents it produces (one per paired RTA).

    Attributes:
        training_id: identity of the training.
        agents: the agents evaluated from this training.
    """

    training_id: str
    agents: tuple[Agent, ...]


@dataclass(frozen=True)
class Plan:
    """The resolved grid."""

    spec: GridSpec
    agents: tuple[Agent, ...]
    trainings: tuple[Training, ...]
    results_dir: Path


def stable_hash(data: Any) -> str:
    """12 hex digits of SHA-256 over the canonical JSON form of `data`."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:12]


def _fail(path: str, message: str) -> GridError:
    return GridError(f"{path}: {message}")


def _keys(
    path: str, data: Mapping[str, Any], allowed: Sequence[str], required: Sequence[str]
) -> None:
    for key in data:
        if key not in allowed:
            raise _fail(
                f"{path}.{key}" if path else str(key), f"unknown key; valid keys: {sorted(allowed)}"
            )
    for key in required:
        if key not in data:
            raise _fail(path or "grid", f"missing required key {key!r}")


def _names(
    path: str,
    value: Any,
    valid: Sequence[str],
    resolve: Callable[[str], str] | None = None,
    choices: str = "",
) -> tuple[str, ...]:
    """The names of one axis: each one of `valid`, or a string that `resolve` accepts (it
    returns the name to record, or raises UnknownEnvError / RTAConfigError / UserCodeError);
    `choices` describes the valid values (default: `valid`)."""
    items = value if isinstance(value, list) else [value]
    if not items:
        raise _fail(path, "must name at least one value")
    names = []
    for i, item in enumerate(items):
        where = f"{path}[{i}]" if isinstance(value, list) else path
        unknown = f"unknown value {item!r}; valid: {choices or list(valid)}"
        if item in valid:
            names.append(item)
        elif resolve is None or not isinstance(item, str):
            raise _fail(where, unknown)
        else:
            try:
                names.append(resolve(item))
            except (UnknownEnvError, RTAConfigError):
                raise _fail(where, unknown) from None
            except UserCodeError as exc:
                raise _fail(where, str(exc)) from None
    if len(set(names)) != len(names):
        raise _fail(path, f"repeated values in {items}")
    return tuple(names)


def _imports(value: Any) -> tuple[str, ...]:
    """The grid's modules, each imported (so the names they register are valid below)."""
    if value is None:
        return ()
    if not isinstance(value, list):
        raise _fail("imports", f"must be a list of module names, got {value!r}")
    for i, name in enumerate(value):
        try:
            import_modules([name])
        except UserCodeError as exc:
            raise _fail(f"imports[{i}]", str(exc)) from None
    return tuple(value)


def _filter_name(name: str) -> str:
    check_filter(name)
    return name


def _seeds(path: str, value: Any) -> tuple[int, ...]:
    items = value if isinstance(value, list) else [value]
    if not items or not all(
        isinstance(s, int) and not isinstance(s, bool) and 0 <= s <= MAX_SEED for s in items
    ):
        raise _fail(path, f"must be a non-empty list of integers in [0, 2**32 - 1], got {value!r}")
    if len(set(items)) != len(items):
        raise _fail(path, f"repeated seeds in {items}")
    return tuple(items)


def _overrides(path: str, value: Any) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping) or not all(isinstance(k, str) for k in value):
        raise _fail(path, "must be a mapping of dotted keys to values")
    return dict(value)


def parse_grid(data: Any) -> GridSpec:
    """Validate the plain data of a grid file (names only; see `plan_grid` for the rest),
    once its `imports` are imported."""
    if not isinstance(data, Mapping):
        raise GridError("grid: the file must hold a mapping at its top level")
    grid_fields = [f.name for f in dataclasses.fields(GridSpec)]
    _keys("", data, grid_fields, ("name", "seeds", "blocks"))
    imports = _imports(data.get("imports"))
    if not isinstance(data["name"], str) or not data["name"].strip():
        raise _fail("name", "must be a non-empty string")
    if not isinstance(data["blocks"], list) or not data["blocks"]:
        raise _fail("blocks", "must be a non-empty list of blocks")
    rta_names = (NO_RTA, *available_filters())
    block_fields = [f.name for f in dataclasses.fields(GridBlock)]
    blocks = []
    for i, raw in enumerate(data["blocks"]):
        path = f"blocks[{i}]"
        if not isinstance(raw, Mapping):
            raise _fail(path, "must be a mapping")
        _keys(path, raw, block_fields, ("env", "algo", "rta", "config"))
        blocks.append(
            GridBlock(
                env=_names(f"{path}.env", raw["env"], list(ENV_IDS), env_name, ENV_CHOICES),
                algo=_names(f"{path}.algo", raw["algo"], ALGOS),
                rta=_names(
                    f"{path}.rta",
                    raw["rta"],
                    rta_names,
                    _filter_name,
                    f"{list(rta_names)} or a filter factory {REFERENCE_FORM}",
                ),
                config=_names(f"{path}.config", raw["config"], list(CONFIGURATIONS)),
                seeds=_seeds(f"{path}.seeds", raw["seeds"])
                if raw.get("seeds") is not None
                else None,
                overrides=_overrides(f"{path}.overrides", raw.get("overrides")),
                preset=_block_preset(f"{path}.preset", raw.get("preset")),
            )
        )
    for key in ("preset", "rta_profile", "task_variant"):
        if key in data and not isinstance(data[key], str):
            raise _fail(key, f"must be a string, got {data[key]!r}")
    if data.get("task_variant", "literal") not in TASK_VARIANTS:
        raise _fail(
            "task_variant",
            f"unknown value {data['task_variant']!r}; valid: {list(TASK_VARIANTS)}",
        )
    if data.get("rta_profile", "paper") not in ("paper", "act3"):
        raise _fail(
            "rta_profile", f"unknown value {data['rta_profile']!r}; valid: ['paper', 'act3']"
        )
    results_dir = data.get("results_dir")
    if results_dir is not None and not isinstance(results_dir, str):
        raise _fail("results_dir", f"must be a path string, got {results_dir!r}")
    return GridSpec(
        name=data["name"],
        seeds=_seeds("seeds", data["seeds"]),
        blocks=tuple(blocks),
        preset=data.get("preset", "sb3"),
        rta_profile=data.get("rta_profile", "paper"),
        task_variant=data.get("task_variant", "literal"),
        overrides=_overrides("overrides", data.get("overrides")),
        results_dir=results_dir,
        imports=imports,
    )


def load_grid(path: str | Path) -> GridSpec:
    """Read and validate a grid file.

    Raises:
        GridError: the file is missing, is not valid YAML, or fails validation.
    """
    p = Path(path)
    if p.is_dir():
        raise GridError(f"{p}: is a folder; expected a grid YAML file (see configs/)")
    if not p.exists():
        raise GridError(f"{p}: no such grid file")
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise GridError(f"{p}: not a text file (not UTF-8); expected a grid YAML file") from None
    except OSError as exc:
        raise GridError(f"{p}: cannot be read: {exc.strerror or exc}") from None
    if "\x00" in text:
        raise GridError(f"{p}: a binary file; expected a grid YAML file") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        raise GridError(f"{p}: malformed YAML{where}: {getattr(exc, 'problem', exc)}") from None
    try:
        return parse_grid(data)
    except GridError as exc:
        raise GridError(f"{p}: {exc}") from None


def _block_preset(path: str, value: Any) -> str | None:
    if value is not None and (not isinstance(value, str) or not value):
        raise _fail(path, f"must be a preset name or a YAML path, got {value!r}")
    return value


def _training_view(config: RunConfig) -> dict[str, Any]:
    """What a training depends on: the RTA only if the configuration trains with it."""
    data = identity_dict(config)
    if not CONFIGURATIONS[config.configuration].rta_in_training:
        data["rta"] = "*"
        data["rta_profile"] = "*"
        data["rta_params"] = "*"
    return data


def plan_grid(spec: GridSpec, results_dir: str | Path | None = None) -> Plan:
    """Resolve every agent of `spec` (names, presets and overrides checked) and group
    them into trainings.

    Raises:
        GridError: a run that cannot be resolved (e.g. a filter not defined for an env, a
            configuration that needs an RTA given `none`, a bad override), naming the block.
    """
    agents: dict[str, Agent] = {}
    for i, block in enumerate(spec.blocks):
        seeds = block.seeds if block.seeds is not None else spec.seeds
        overrides = {
            "rta_profile": spec.rta_profile,
            "task_variant": spec.task_variant,
            **spec.overrides,
            **block.overrides,
        }
        for env, algo, rta_name, config_name, seed in itertools.product(
            block.env, block.algo, block.rta, block.config, seeds
        ):
            run = RunSpec(
                env=env,
                algo=algo,
                rta=rta_name,
                config=config_name,
                seed=seed,
                preset=block.preset if block.preset is not None else spec.preset,
                overrides=overrides,
                imports=spec.imports,
            )
            try:
                config, _ = resolve_config(run)
            except (TrainingConfigError, ValueError, KeyError) as exc:
                raise GridError(
                    f"blocks[{i}] (env={env}, algo={algo}, rta={rta_name}, "
                    f"config={config_name}, seed={seed}): {exc}"
                ) from None
            run_id = stable_hash(identity_dict(config))
            if run_id in agents:
                continue  # the same agent named by two blocks is planned once
            agents[run_id] = Agent(
                config,
                run_id,
                stable_hash(_training_view(config)),
                f"{config.run_name}-{run_id}",
                block=i,
            )
    groups: dict[str, list[Agent]] = {}
    for agent in agents.values():
        groups.setdefault(agent.training_id, []).append(agent)
    trainings = tuple(Training(tid, tuple(group)) for tid, group in groups.items())
    where = Path(results_dir or spec.results_dir or Path("results") / spec.name)
    return Plan(spec, tuple(agents.values()), trainings, where)


def describe(plan: Plan) -> str:
    """A human-readable summary of the plan (used by `--dry-run`)."""
    lines = [f"grid {plan.spec.name!r} -> {plan.results_dir}"]
    counts: dict[tuple[str, str], list[int]] = {}
    for agent in plan.agents:
        key = (agent.config.env, agent.config.algo)
        counts.setdefault(key, [0, 0])[0] += 1
    for training in plan.trainings:
        c = training.agents[0].config
        counts[(c.env, c.algo)][1] += 1
    lines.append(f"{'env':10} {'algo':5} {'agents':>7} {'trainings':>10}")
    for (env, algo), (n_agents, n_trainings) in sorted(counts.items()):
        lines.append(f"{env:10} {algo:5} {n_agents:7d} {n_trainings:10d}")
    steps = sum(t.agents[0].config.total_timesteps for t in plan.trainings)
    lines.append(
        f"total: {len(plan.agents)} agents, {len(plan.trainings)} trainings, "
        f"{steps:,} training steps"
    )
    return "\n".join(lines)


def grid_to_yaml(spec: GridSpec) -> str:
    """The YAML form of a grid (as stored beside its results)."""
    return yaml.safe_dump(to_dict(spec), sort_keys=False)

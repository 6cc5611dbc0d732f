"""Grid files: the YAML schema, its strict validation, and the planned agents and trainings."""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from rta_ablation.envs.registration import ENV_CHOICES, ENV_IDS, UnknownEnvError, env_name
from rta_ablation.envs.variants import DEFAULT_TASK_VARIANT, TASK_VARIANTS
from rta_ablation.errors import UserError
from rta_ablation.experiment.store import runs_dir
from rta_ablation.rta import RTAConfigError, available_filters, check_filter
from rta_ablation.training.config import (
    MAX_SEED,
    InitFrom,
    RunConfig,
    check_punishment_scale,
    identity_dict,
    stable_hash,
)
from rta_ablation.training.configurations import CONFIGURATIONS
from rta_ablation.training.parents import check_parent
from rta_ablation.training.resolve import RunSpec, resolve_config
from rta_ablation.training.schema import OMITTED_WHEN_EMPTY, TrainingConfigError, to_dict
from rta_ablation.user_code import REFERENCE_FORM, UserCodeError, import_modules

ALGOS = ("ppo", "sac")
NO_RTA = "none"

DEFAULT_PRESET = "sb3"
"""The preset of a grid that names none."""

DEFAULT_SEEDS_PER_PROCESS = 8
"""Seeds of a SAC cell trained together in one process unless a grid says otherwise: the
stacked update's gain per agent levels off from 8 (docs/training.md, "Seeds trained
together")."""


class GridError(UserError, ValueError):
    """A grid file is missing, malformed, or names an unknown key or value."""


@dataclass(frozen=True)
class ParentRef:
    """Where a block's runs start from: the runs of an earlier block, or one run folder.

    Attributes:
        block: the parent block's `name` or index; each run starts from the parent block's
            run of the same env, algorithm and seed.
        run: a finished run folder (absolute, or relative to the working directory) every
            run of the block starts from.
        rta: with `block`, only the parent block's runs with this filter.
        config: with `block`, only the parent block's runs with this configuration.
        punishment_scale: with `block`, only the parent block's runs at this level.
    """

    block: str | int | None = field(default=None, metadata={OMITTED_WHEN_EMPTY: True})
    run: str | None = field(default=None, metadata={OMITTED_WHEN_EMPTY: True})
    rta: str | None = field(default=None, metadata={OMITTED_WHEN_EMPTY: True})
    config: str | None = field(default=None, metadata={OMITTED_WHEN_EMPTY: True})
    punishment_scale: float | None = field(default=None, metadata={OMITTED_WHEN_EMPTY: True})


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
        punishment_scale: punishment levels (`RunConfig.punishment_scale`) of the block's
            punishing configurations, an axis like the others; the block's other
            configurations are planned once, at the default level. None: the default only.
        name: a name other blocks' `init_from` can refer to (else they use the index).
        init_from: where this block's runs start from (see `ParentRef`); None: fresh
            models.
    """

    env: tuple[str, ...]
    algo: tuple[str, ...]
    rta: tuple[str, ...]
    config: tuple[str, ...]
    seeds: tuple[int, ...] | None = None
    overrides: Mapping[str, Any] = field(default_factory=dict)
    preset: str | None = None
    punishment_scale: tuple[float, ...] | None = field(
        default=None, metadata={OMITTED_WHEN_EMPTY: True}
    )
    name: str | None = field(default=None, metadata={OMITTED_WHEN_EMPTY: True})
    init_from: ParentRef | None = field(default=None, metadata={OMITTED_WHEN_EMPTY: True})


@dataclass(frozen=True)
class GridSpec:
    """A grid file.

    Attributes:
        name: the grid's name (default results folder `results/<name>`).
        seeds: training seeds of every block that names none.
        blocks: the sub-grids.
        preset: hyperparameter preset of every run (`sb3`, `spinup` or a YAML path).
        rta_profile: filter design profile (`paper` or `act3`).
        task_variant: named env parameters of every run (`act3`, the default, or `literal`;
            see `rta_ablation.envs.TASK_VARIANTS`); a block can change it in its `overrides`.
        overrides: dotted-key changes for every run (e.g. `total_timesteps`,
            `evaluation.every`); none means the preset's paper budgets.
        results_dir: where results go; None means `results/<name>`.
        imports: modules imported before the rest of the file is checked (they can register
            envs and filters); every run records them.
        seeds_per_process: the most trainings of one cell (SAC; the same in all but the
            seed) trained together in one process, their gradient updates stacked
            (`rta_ablation.training.group`); 1 trains every training alone. The default is
            `DEFAULT_SEEDS_PER_PROCESS` (docs/training.md, "Seeds trained together").
    """

    name: str
    seeds: tuple[int, ...]
    blocks: tuple[GridBlock, ...]
    preset: str = DEFAULT_PRESET
    rta_profile: str = "paper"
    task_variant: str = DEFAULT_TASK_VARIANT
    overrides: Mapping[str, Any] = field(default_factory=dict)
    results_dir: str | None = None
    imports: tuple[str, ...] = field(default=(), metadata={OMITTED_WHEN_EMPTY: True})
    seeds_per_process: int = DEFAULT_SEEDS_PER_PROCESS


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
        parent: run id of the agent of this grid it starts from (`init_from`); None for a
            fresh model or a parent outside the grid.
    """

    config: RunConfig
    run_id: str
    training_id: str
    folder: str
    block: int = 0
    parent: str | None = None


@dataclass(frozen=True)
class Training:
    """One training of the grid and the agents it produces (one per paired RTA).

    Attributes:
        training_id: identity of the training.
        agents: the agents evaluated from this training.
        after: trainings of this grid that must finish first (those of its agents'
            parents).
    """

    training_id: str
    agents: tuple[Agent, ...]
    after: tuple[str, ...] = ()


@dataclass(frozen=True)
class Plan:
    """The resolved grid."""

    spec: GridSpec
    agents: tuple[Agent, ...]
    trainings: tuple[Training, ...]
    results_dir: Path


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


def _levels(path: str, value: Any, block: Mapping[str, Any]) -> tuple[float, ...] | None:
    """The punishment levels of a block: numbers > 0, at least one punishing configuration."""
    if value is None:
        return None
    items = value if isinstance(value, list) else [value]
    if not items:
        raise _fail(path, "must name at least one level")
    levels = []
    for i, item in enumerate(items):
        where = f"{path}[{i}]" if isinstance(value, list) else path
        try:
            levels.append(check_punishment_scale(where, item))
        except TrainingConfigError as exc:
            raise GridError(str(exc)) from None
    if len(set(levels)) != len(levels):
        raise _fail(path, f"repeated levels in {items}")
    configs = block["config"] if isinstance(block["config"], list) else [block["config"]]
    if not any(c in CONFIGURATIONS and CONFIGURATIONS[c].punishes for c in configs):
        punishing = [name for name, c in CONFIGURATIONS.items() if c.punishes]
        raise _fail(path, f"the block has no punishing configuration (one of {punishing})")
    overrides = block.get("overrides")
    if isinstance(overrides, Mapping) and "punishment_scale" in overrides:
        raise _fail(path, "given both as an axis and in the block's overrides; keep one")
    return tuple(levels)


def _block_name(path: str, value: Any, earlier: Sequence[GridBlock]) -> str | None:
    if value is None:
        return None
    if not isinstance(value, str) or not value.strip():
        raise _fail(path, f"must be a non-empty string, got {value!r}")
    if any(b.name == value for b in earlier):
        raise _fail(path, f"another block is named {value!r} already")
    return value


_PARENT_KEYS = [f.name for f in dataclasses.fields(ParentRef)]


def _parent_ref(
    path: str, value: Any, index: int, earlier: Sequence[GridBlock]
) -> ParentRef | None:
    """A block's `init_from`: a run folder string, or a mapping naming an earlier block (or
    a run folder under `run`)."""
    if value is None:
        return None
    if isinstance(value, str):
        value = {"run": value}
    if not isinstance(value, Mapping):
        raise _fail(path, f"must be a run folder or a mapping with `block`, got {value!r}")
    _keys(path, value, _PARENT_KEYS, ())
    ref = {k: v for k, v in value.items() if v is not None}
    if ("block" in ref) == ("run" in ref):
        raise _fail(path, "give exactly one of `block` (an earlier block) and `run` (a folder)")
    if "run" in ref:
        if not isinstance(ref["run"], str) or not ref["run"]:
            raise _fail(f"{path}.run", f"must be a run folder path, got {ref['run']!r}")
        narrowing = sorted(set(ref) - {"run"})
        if narrowing:
            raise _fail(path, f"{narrowing} narrow a parent block; a run folder is one run")
        return ParentRef(run=ref["run"])
    block = ref["block"]
    names = [b.name for b in earlier]
    if isinstance(block, bool) or not isinstance(block, (int, str)):
        raise _fail(f"{path}.block", f"must be a block name or index, got {block!r}")
    if isinstance(block, int) and not 0 <= block < index:
        raise _fail(
            f"{path}.block",
            f"index {block} is not an earlier block (a block starts from blocks before it: "
            f"0 to {index - 1})",
        )
    if isinstance(block, str) and block not in names:
        raise _fail(
            f"{path}.block",
            f"no earlier block named {block!r}; earlier names: {[n for n in names if n]}",
        )
    for key in ("rta", "config"):
        if key in ref and not isinstance(ref[key], str):
            raise _fail(f"{path}.{key}", f"must be a name, got {ref[key]!r}")
    level = ref.get("punishment_scale")
    if level is not None:
        try:
            level = check_punishment_scale(f"{path}.punishment_scale", level)
        except TrainingConfigError as exc:
            raise GridError(str(exc)) from None
    return ParentRef(
        block=block, rta=ref.get("rta"), config=ref.get("config"), punishment_scale=level
    )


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
    blocks: list[GridBlock] = []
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
                punishment_scale=_levels(
                    f"{path}.punishment_scale", raw.get("punishment_scale"), raw
                ),
                name=_block_name(f"{path}.name", raw.get("name"), blocks),
                init_from=_parent_ref(f"{path}.init_from", raw.get("init_from"), i, blocks),
            )
        )
    for key in ("preset", "rta_profile", "task_variant"):
        if key in data and not isinstance(data[key], str):
            raise _fail(key, f"must be a string, got {data[key]!r}")
    if data.get("task_variant", DEFAULT_TASK_VARIANT) not in TASK_VARIANTS:
        raise _fail(
            "task_variant",
            f"unknown value {data['task_variant']!r}; valid: {list(TASK_VARIANTS)}",
        )
    if data.get("rta_profile", "paper") not in ("paper", "act3"):
        raise _fail(
            "rta_profile", f"unknown value {data['rta_profile']!r}; valid: ['paper', 'act3']"
        )
    k = data.get("seeds_per_process", DEFAULT_SEEDS_PER_PROCESS)
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise _fail("seeds_per_process", f"must be an integer >= 1, got {k!r}")
    results_dir = data.get("results_dir")
    if results_dir is not None and not isinstance(results_dir, str):
        raise _fail("results_dir", f"must be a path string, got {results_dir!r}")
    return GridSpec(
        name=data["name"],
        seeds=_seeds("seeds", data["seeds"]),
        blocks=tuple(blocks),
        preset=data.get("preset", DEFAULT_PRESET),
        rta_profile=data.get("rta_profile", "paper"),
        task_variant=data.get("task_variant", DEFAULT_TASK_VARIANT),
        overrides=_overrides("overrides", data.get("overrides")),
        results_dir=results_dir,
        imports=imports,
        seeds_per_process=k,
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


def training_view(config: RunConfig) -> dict[str, Any]:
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
    where_results = Path(results_dir or spec.results_dir or Path("results") / spec.name)
    agents: dict[str, Agent] = {}
    named: list[list[Agent]] = []  # every agent each block names, also those planned before
    for i, block in enumerate(spec.blocks):
        named.append([])
        seeds = block.seeds if block.seeds is not None else spec.seeds
        overrides = {
            "rta_profile": spec.rta_profile,
            "task_variant": spec.task_variant,
            **spec.overrides,
            **block.overrides,
        }
        if block.punishment_scale is not None and "punishment_scale" in spec.overrides:
            raise GridError(
                f"blocks[{i}].punishment_scale: the grid's overrides set punishment_scale "
                "too; keep one"
            )
        for env, algo, rta_name, config_name, seed in itertools.product(
            block.env, block.algo, block.rta, block.config, seeds
        ):
            levels: tuple[float | None, ...] = (None,)
            if block.punishment_scale is not None and CONFIGURATIONS[config_name].punishes:
                levels = block.punishment_scale
            for level in levels:
                run = RunSpec(
                    env=env,
                    algo=algo,
                    rta=rta_name,
                    config=config_name,
                    seed=seed,
                    preset=block.preset if block.preset is not None else spec.preset,
                    overrides=overrides
                    if level is None
                    else {**overrides, "punishment_scale": level},
                    imports=spec.imports,
                    init_from=_external_parent(block.init_from),
                )
                where = (
                    f"blocks[{i}] (env={env}, algo={algo}, rta={rta_name}, "
                    f"config={config_name}, seed={seed}"
                    + ("" if level is None else f", punishment_scale={level:g}")
                    + ")"
                )
                parent = None
                try:
                    config, _ = resolve_config(run)
                    if block.init_from is not None and block.init_from.block is not None:
                        parent = _parent_agent(spec, block.init_from, named, config)
                        folder = (runs_dir(where_results) / parent.folder).resolve()
                        record = InitFrom(folder=str(folder), run_id=parent.run_id)
                        config = dataclasses.replace(config, init_from=record)
                        check_parent(config, parent.config)
                except (TrainingConfigError, ValueError, KeyError) as exc:
                    raise GridError(f"{where}: {exc}") from None
                run_id = stable_hash(identity_dict(config))
                if run_id in agents:
                    named[i].append(agents[run_id])
                    continue  # the same agent named by two blocks is planned once
                agents[run_id] = Agent(
                    config,
                    run_id,
                    stable_hash(training_view(config)),
                    f"{config.run_name}-{run_id}",
                    block=i,
                    parent=parent.run_id if parent is not None else None,
                )
                named[i].append(agents[run_id])
    groups: dict[str, list[Agent]] = {}
    for agent in agents.values():
        groups.setdefault(agent.training_id, []).append(agent)
    trainings = tuple(
        Training(
            tid,
            tuple(group),
            after=tuple(dict.fromkeys(agents[a.parent].training_id for a in group if a.parent)),
        )
        for tid, group in groups.items()
    )
    return Plan(spec, tuple(agents.values()), trainings, where_results)


def _external_parent(ref: ParentRef | None) -> str | None:
    """The run folder of a block that starts from one outside the grid."""
    return ref.run if ref is not None and ref.run is not None else None


def _parent_agent(
    spec: GridSpec, ref: ParentRef, named: Sequence[Sequence[Agent]], child: RunConfig
) -> Agent:
    """The agent of the parent block a child run starts from: the same env, algorithm and
    seed, narrowed by the reference's filter, configuration and level.

    Raises:
        GridError: none or several such agents.
    """
    index = (
        ref.block
        if isinstance(ref.block, int)
        else next(j for j, b in enumerate(spec.blocks) if b.name == ref.block)
    )
    wanted = {"env": child.env, "algo": child.algo, "seed": child.seed}
    narrow = {
        "rta": ref.rta,
        "configuration": ref.config,
        "punishment_scale": ref.punishment_scale,
    }
    wanted.update({k: v for k, v in narrow.items() if v is not None})
    found = [a for a in named[index] if all(getattr(a.config, k) == v for k, v in wanted.items())]
    label = f"init_from block {ref.block!r}"
    if not found:
        raise GridError(
            f"{label} has no run with {wanted}; its runs: "
            f"{sorted({(a.config.env, a.config.algo, a.config.seed) for a in named[index]})}"
        )
    if len(found) > 1:
        raise GridError(
            f"{label} has {len(found)} runs with {wanted} ({', '.join(a.folder for a in found)});"
            " narrow init_from with rta, config or punishment_scale"
        )
    return found[0]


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
    from rta_ablation.experiment.groups import group_tasks

    tasks = group_tasks(plan.trainings, plan.spec.seeds_per_process)
    together = [task for task in tasks if len(task) > 1]
    if together:
        lines.append(
            f"seeds per process: up to {plan.spec.seeds_per_process}: "
            f"{sum(len(t) for t in together)} SAC trainings in {len(together)} groups, "
            f"{len(tasks)} tasks in all"
        )
    waiting = sum(1 for t in plan.trainings if t.after)
    if waiting:
        lines.append(
            f"{waiting} training(s) start from the model of another training of the grid and "
            "run after it"
        )
    return "\n".join(lines)


def grid_to_yaml(spec: GridSpec) -> str:
    """The YAML form of a grid (as stored beside its results)."""
    return yaml.safe_dump(to_dict(spec), sort_keys=False)

"""Find and load the hyperparameter presets (<algo>_<env>_<name>.yaml, shipped in the package)."""

from __future__ import annotations

import functools
import os
from importlib import resources
from pathlib import Path

from rta_ablation.envs.registration import ENV_IDS
from rta_ablation.training.config import Preset
from rta_ablation.training.schema import TrainingConfigError, load_yaml

PRESETS_ENV_VAR = "RTA_ABLATION_PRESETS"
"""Environment variable naming a folder of presets that replaces the shipped ones."""

ANY_ENV = "any"
"""The `env` of the presets for envs that have none of their own (users' envs): files
`<algo>_any_<name>.yaml`, shipped for `sb3` (stable-baselines3's defaults)."""


def shipped_presets_dir() -> Path:
    """The presets installed with the package (`rta_ablation/data/presets/`)."""
    return Path(str(resources.files("rta_ablation").joinpath("data").joinpath("presets")))


def presets_dir() -> Path:
    """The presets folder: $RTA_ABLATION_PRESETS, else the package's own presets."""
    override = os.environ.get(PRESETS_ENV_VAR)
    if override:
        return Path(override)
    return shipped_presets_dir()


def _has_own_presets(algo: str, env: str) -> bool:
    return env in ENV_IDS or bool(_found_presets(algo, env))


def preset_file(algo: str, env: str, name: str) -> Path:
    """Where the preset `name` of `algo` on `env` lives (an env with no presets of its own,
    such as a user's, takes the `any` presets)."""
    owner = env if _has_own_presets(algo, env) else ANY_ENV
    return presets_dir() / f"{algo}_{owner}_{name}.yaml"


def available_presets(algo: str, env: str) -> tuple[str, ...]:
    """Preset names found for `algo` on `env`."""
    return _found_presets(algo, env if _has_own_presets(algo, env) else ANY_ENV)


def _found_presets(algo: str, env: str) -> tuple[str, ...]:
    folder = presets_dir()
    prefix = f"{algo}_{env}_"
    if not folder.is_dir() or "/" in env:
        return ()
    return tuple(sorted(p.stem[len(prefix) :] for p in folder.glob(f"{prefix}*.yaml")))


def _is_path(name: str) -> bool:
    return name.endswith((".yaml", ".yml")) or os.sep in name


def load_preset(name: str, algo: str, env: str) -> tuple[Preset, Path]:
    """Load a preset by name (or by path to a YAML file) and check it fits `algo` and `env`.

    Raises:
        TrainingConfigError: unknown preset (listing the available ones), unknown keys, or
            a preset written for another algorithm or env.
    """
    path = Path(name) if _is_path(name) else preset_file(algo, env, name)
    if not path.is_file():
        if _is_path(name):
            raise TrainingConfigError(f"preset file {path} does not exist")
        found = available_presets(algo, env)
        raise TrainingConfigError(
            f"unknown preset {name!r} for {algo} on {env}; valid presets: {list(found)} "
            f"(looked in {presets_dir()}; set ${PRESETS_ENV_VAR} or pass a YAML path)"
        )
    stat = path.stat()
    preset = _read_preset(str(path.resolve()), stat.st_mtime_ns, stat.st_size)
    if preset.algo != algo or preset.env not in (env, ANY_ENV):
        raise TrainingConfigError(
            f"preset {path} is for {preset.algo} on {preset.env}, not {algo} on {env}"
        )
    return preset, path


@functools.lru_cache(maxsize=256)
def _read_preset(path: str, mtime_ns: int, size: int) -> Preset:
    """The preset in `path`, read once per version of the file (a grid resolves hundreds of
    runs from a few presets; `Preset` is immutable, so the runs can share it)."""
    del mtime_ns, size  # part of the cache key only
    return load_yaml(Preset, Path(path))

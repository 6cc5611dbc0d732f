"""Configuration dataclasses of a training run, their YAML form and dotted overrides."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

from rta_ablation.envs.variants import DEFAULT_TASK_VARIANT
from rta_ablation.rows import ACTION_MODES, DETERMINISTIC_ACTIONS, NOMINAL_NOISE, NoiseLevel
from rta_ablation.training.schema import (
    OMITTED_WHEN_DEFAULT,
    OMITTED_WHEN_EMPTY,
    TrainingConfigError,
    from_dict,
    to_dict,
)
from rta_ablation.user_code import file_label

ALGORITHMS = ("ppo", "sac")
"""Algorithm names a run accepts."""


def check_algo(name: str) -> None:
    """Raise TrainingConfigError unless `name` is a known algorithm."""
    if name not in ALGORITHMS:
        raise TrainingConfigError(
            f"unknown algorithm {name!r}; valid algorithms: {list(ALGORITHMS)}"
        )


DEFAULT_CHECKPOINT_EVERY = 100_000
"""Steps between checkpoints by default: about 10 minutes of a SAC docking training at the
paper's budget on one core (150-200 steps/s) and a few minutes of a PPO one; a checkpoint
costs well under 1% of that time (docs/training.md, "Checkpoints")."""

DEFAULT_PUNISHMENT_SCALE = 1.0
"""The punishment level of the paper: safety components enter the learning reward as they
are."""


def _positive_int(owner: str, name: str, value: object) -> None:
    if not (isinstance(value, int) and not isinstance(value, bool) and value > 0):
        raise TrainingConfigError(f"{owner}.{name} must be a positive int, got {value!r}")


def _in_unit_interval(owner: str, name: str, value: float) -> None:
    if not 0.0 <= value <= 1.0:
        raise TrainingConfigError(f"{owner}.{name} must be in [0, 1], got {value!r}")


def _std_levels(value: float | tuple[float, ...]) -> tuple[float, ...]:
    return value if isinstance(value, tuple) else (value,)


def _number_text(value: float) -> str:
    return f"{value:g}"


@dataclass(frozen=True)
class NoiseConfig:
    """One setting of an evaluation under noise and model mismatch (see docs/training.md).

    The RTA filters keep the nominal model: they are built from the env with its nominal
    parameters, while the plant that steps is perturbed and noisy.

    Attributes:
        label: the setting's name in the rows' `noise` column; "" names it by its levels,
            e.g. `obs=0.05`, `act=0.5`, `mass*1.2` or `obs=0.05,mass*1.2` (`nominal` for no
            noise at all). "none" is reserved for the nominal evaluation's rows.
        obs_std: standard deviation of the zero-mean Gaussian noise added to every
            observation the policy sees, in observation units (after any observation
            scaling of the env): one number for every component, or one per component. The
            filters read the exact state.
        action_std: standard deviation of the Gaussian noise added to the executed action,
            after the RTA (the actuator's error; the filter does not see it), in action
            units (N·m, N), before the env clips it: one number or one per component.
        params: plant parameter → factor on its nominal value, e.g. `{mass: 1.2}`; the
            names a parameter dataclass declares in `DYNAMICS_FIELDS` (pendulum: g, length,
            mass; docking: mass, mean_motion).
        seed: the noise seed: an episode's noise depends on it and on the episode's reset
            seed alone.
    """

    label: str = ""
    obs_std: float | tuple[float, ...] = 0.0
    action_std: float | tuple[float, ...] = 0.0
    params: dict[str, float] = field(default_factory=dict)
    seed: int = 0

    def __post_init__(self) -> None:
        where = f"noise {self.label!r}" if self.label else "noise setting"
        for name in ("obs_std", "action_std"):
            if isinstance(getattr(self, name), list):
                object.__setattr__(self, name, tuple(getattr(self, name)))
            levels = _std_levels(getattr(self, name))
            if not levels or not all(
                isinstance(v, (int, float))
                and not isinstance(v, bool)
                and math.isfinite(v)
                and v >= 0.0
                for v in levels
            ):
                raise TrainingConfigError(
                    f"{where}: {name} must be a number >= 0 or a non-empty list "
                    f"of them, got {getattr(self, name)!r}"
                )
        if not isinstance(self.params, Mapping):
            raise TrainingConfigError(
                f"{where}: params must map parameter names to factors, got {self.params!r}"
            )
        for key, factor in self.params.items():
            if (
                not isinstance(key, str)
                or isinstance(factor, bool)
                or not (isinstance(factor, (int, float)) and math.isfinite(factor) and factor > 0.0)
            ):
                raise TrainingConfigError(
                    f"{where}: params maps a parameter name to a factor > 0, got "
                    f"{key!r}: {factor!r}"
                )
        check_seed(f"{where}: seed", self.seed)
        if self.label == NOMINAL_NOISE:
            raise TrainingConfigError(
                f"noise label {NOMINAL_NOISE!r} is reserved for the nominal evaluation; choose "
                "another label"
            )

    @property
    def name(self) -> str:
        """The label, or one made of the levels when the label is empty."""
        if self.label:
            return self.label
        parts = []
        for key, value in (("obs", self.obs_std), ("act", self.action_std)):
            levels = _std_levels(value)
            if any(levels):
                text = ",".join(_number_text(v) for v in levels)
                parts.append(f"{key}={text if len(levels) == 1 else f'[{text}]'}")
        parts += [f"{k}*{_number_text(v)}" for k, v in sorted(self.params.items())]
        return ",".join(parts) or "nominal"

    def level(self) -> NoiseLevel:
        """The setting as its episode rows record it."""
        return NoiseLevel(
            label=self.name,
            seed=self.seed,
            obs_std=float(max(_std_levels(self.obs_std))),
            action_std=float(max(_std_levels(self.action_std))),
            factors={k: float(v) for k, v in self.params.items()},
        )


PER_ROW_FORWARD = "per_row"
BATCHED_FORWARD = "batched"
FORWARD_MODES: tuple[str, ...] = (PER_ROW_FORWARD, BATCHED_FORWARD)
"""The values of `EvalConfig.forward`."""


@dataclass(frozen=True)
class EvalConfig:
    """When and how the frozen deterministic policy is evaluated.

    Attributes:
        every: environment steps between two evaluations during training.
        episodes: episodes with the RTA and as many without, per evaluation during training.
        final_episodes: episodes with the RTA and as many without after training.
        at_start: also evaluate the untrained policy (timestep 0).
        seed_offset: evaluation episode i resets with seed `seed_offset + i`; the same list
            for every run, so configurations and seeds are compared on the same episodes.
        batched: play an evaluation's episodes side by side, their envs stepping in
            lockstep (False: one after another). The rows are byte-identical either way,
            so run ids leave it out (see `EXECUTION_KEYS`).
        vectorised: with `batched`, step the episodes as arrays where the env and filters
            declare vector forms (`envs.batch`, `rta.batch`; the docking envs and the simplex
            filters do): bitwise the same rows, in less time; run ids leave it out too.
        noise: settings the final evaluation is repeated under, each on the same episodes
            (seeds) as the nominal one, with and without the RTA; their rows go to
            `noise_eval.csv` (`final_eval.csv` stays nominal). Not written while empty.
        noise_periodic: also repeat every periodic evaluation under each `noise` setting
            (phase "train" rows in `noise_eval.csv`, before the final ones); needs `noise`.
            Training and the nominal rows are the same either way (tested).
        actions: how the policy acts in every evaluation: "deterministic" (the mode of its
            distribution, SB3's `predict(deterministic=True)`) or "sampled" (drawn from its
            Gaussian, with noise seeded by each episode's reset seed alone, so rows are
            reproducible and the modes and filters of one seed play the same noise; it
            never draws from the training's random streams, so training is the same
            either way). Rows record it in their `actions` column. Not written while
            deterministic, so run ids of deterministic runs are those of before the setting.
        forward: how a batched evaluation runs the policy: "per_row" (each episode's
            observation through the policy alone, bitwise what the sequential evaluation
            computes) or "batched" (one forward pass for all running episodes, as SB3's
            `predict` of a batch: a matrix product over the batch rounds the actions'
            last bits differently, so the rows differ slightly; docs/training.md gives the
            measured difference). Not written while per_row, so run ids of per-row runs
            are those of before the setting.
    """

    every: int = 10_000
    episodes: int = 10
    final_episodes: int = 100
    at_start: bool = True
    seed_offset: int = 1_000_000
    batched: bool = True
    vectorised: bool = True
    noise: tuple[NoiseConfig, ...] = field(default=(), metadata={OMITTED_WHEN_EMPTY: True})
    noise_periodic: bool = field(default=False, metadata={OMITTED_WHEN_DEFAULT: True})
    actions: str = field(default=DETERMINISTIC_ACTIONS, metadata={OMITTED_WHEN_DEFAULT: True})
    forward: str = field(default=PER_ROW_FORWARD, metadata={OMITTED_WHEN_DEFAULT: True})

    def __post_init__(self) -> None:
        for name in ("every", "episodes", "final_episodes"):
            _positive_int("evaluation", name, getattr(self, name))
        if self.forward not in FORWARD_MODES:
            raise TrainingConfigError(
                f"evaluation.forward must be one of {list(FORWARD_MODES)}, got {self.forward!r}"
            )
        if self.actions not in ACTION_MODES:
            raise TrainingConfigError(
                f"evaluation.actions must be one of {list(ACTION_MODES)}, got {self.actions!r}"
            )
        if self.seed_offset < 0:
            raise TrainingConfigError(
                f"evaluation.seed_offset must be >= 0, got {self.seed_offset}"
            )
        check_noise_names(self.noise, "evaluation.noise")
        if self.noise_periodic and not self.noise:
            raise TrainingConfigError(
                "evaluation.noise_periodic is true but evaluation.noise is empty: add the "
                "noise settings to evaluate under, or set noise_periodic to false"
            )


PPO_STYLES = ("sb3", "spinup")
ACTIVATIONS = ("tanh", "relu")


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyperparameters; the defaults are stable-baselines3's.

    Attributes:
        style: "sb3" (plain SB3 PPO) or "spinup" (Spinning Up semantics: separate actor and
            critic optimizers, the critic trained for all `n_epochs` even after the KL stop,
            the KL estimate mean(log π_old − log π), reward-to-go value targets, full batch,
            no gradient clipping); see docs/training.md.
        n_steps: environment steps per update (the paper's "epoch length").
        batch_size: minibatch size; None means the whole rollout (full batch).
        n_epochs: passes over the rollout per update (the paper's "updates per epoch").
        gamma: discount factor.
        gae_lambda: GAE λ.
        clip_range: PPO clip ratio.
        learning_rate: actor learning rate; with style "sb3" the single optimizer's.
        critic_learning_rate: critic learning rate (style "spinup" only); None means
            `learning_rate`.
        target_kl: early stopping threshold (the stop happens at 1.5 × target_kl); None
            disables it.
        max_grad_norm: gradient norm clip; None disables clipping.
        ent_coef: entropy bonus coefficient (style "sb3").
        vf_coef: value loss coefficient in SB3's joint loss (style "sb3").
        normalize_advantage: standardise advantages over each (mini)batch.
        net_arch_pi: hidden layer sizes of the actor.
        net_arch_vf: hidden layer sizes of the critic.
        activation: hidden activation, "tanh" or "relu".
        log_std_init: initial log standard deviation of the Gaussian policy.
        ortho_init: SB3's orthogonal initialisation (False: PyTorch's default init).
    """

    style: Literal["sb3", "spinup"] = "sb3"
    n_steps: int = 2048
    batch_size: int | None = 64
    n_epochs: int = 10
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    learning_rate: float = 3e-4
    critic_learning_rate: float | None = None
    target_kl: float | None = None
    max_grad_norm: float | None = 0.5
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    normalize_advantage: bool = True
    net_arch_pi: tuple[int, ...] = (64, 64)
    net_arch_vf: tuple[int, ...] = (64, 64)
    activation: Literal["tanh", "relu"] = "tanh"
    log_std_init: float = 0.0
    ortho_init: bool = True

    def __post_init__(self) -> None:
        for name in ("n_steps", "n_epochs"):
            _positive_int("ppo", name, getattr(self, name))
        if self.batch_size is not None:
            _positive_int("ppo", "batch_size", self.batch_size)
        _in_unit_interval("ppo", "gamma", self.gamma)
        _in_unit_interval("ppo", "gae_lambda", self.gae_lambda)
        if self.n_steps < 2:
            raise TrainingConfigError(f"ppo.n_steps must be >= 2, got {self.n_steps}")
        if self.style == "sb3" and self.critic_learning_rate is not None:
            raise TrainingConfigError(
                "ppo.critic_learning_rate needs ppo.style 'spinup': SB3's PPO trains actor and "
                "critic with one optimizer (set critic_learning_rate to null or the style to "
                "spinup)"
            )
        if self.style == "spinup":
            if self.batch_size is not None:
                raise TrainingConfigError(
                    "ppo.style 'spinup' uses full-batch updates: set ppo.batch_size to null"
                )
            if self.max_grad_norm is not None:
                raise TrainingConfigError(
                    "ppo.style 'spinup' does not clip gradients: set ppo.max_grad_norm to null"
                )
            if self.ent_coef != 0.0:
                raise TrainingConfigError(
                    "ppo.style 'spinup' has no entropy bonus: set ppo.ent_coef to 0"
                )

    @property
    def actor_lr(self) -> float:
        """Learning rate of the actor."""
        return self.learning_rate

    @property
    def critic_lr(self) -> float:
        """Learning rate of the critic (equal to the actor's with style "sb3")."""
        return (
            self.learning_rate if self.critic_learning_rate is None else (self.critic_learning_rate)
        )


@dataclass(frozen=True)
class SACConfig:
    """SAC hyperparameters; the defaults are stable-baselines3's.

    Attributes:
        learning_rate: learning rate of the actor, the critics (and α when learnt).
        buffer_size: replay buffer capacity (transitions).
        learning_starts: gradient updates start after this many steps (the paper's
            "update after").
        start_steps: uniform random actions for this many first steps; None keeps SB3's
            coupling (random actions until `learning_starts`).
        batch_size: minibatch size.
        tau: target network soft update rate (1 − polyak).
        gamma: discount factor.
        ent_coef: entropy coefficient α: a number (fixed) or "auto" (learnt).
        train_freq: environment steps between two training phases.
        gradient_steps: gradient steps per training phase.
        net_arch: hidden layer sizes of the actor and of each critic.
        activation: hidden activation, "relu" or "tanh".
    """

    learning_rate: float = 3e-4
    buffer_size: int = 1_000_000
    learning_starts: int = 100
    start_steps: int | None = None
    batch_size: int = 256
    tau: float = 0.005
    gamma: float = 0.99
    ent_coef: float | str = "auto"
    train_freq: int = 1
    gradient_steps: int = 1
    net_arch: tuple[int, ...] = (256, 256)
    activation: Literal["tanh", "relu"] = "relu"

    def __post_init__(self) -> None:
        for name in ("buffer_size", "batch_size", "train_freq", "gradient_steps"):
            _positive_int("sac", name, getattr(self, name))
        if self.learning_starts < 0:
            raise TrainingConfigError(
                f"sac.learning_starts must be >= 0, got {self.learning_starts}"
            )
        if self.start_steps is not None and self.start_steps < 0:
            raise TrainingConfigError(f"sac.start_steps must be >= 0, got {self.start_steps}")
        _in_unit_interval("sac", "tau", self.tau)
        _in_unit_interval("sac", "gamma", self.gamma)
        if isinstance(self.ent_coef, str) and not self.ent_coef.startswith("auto"):
            raise TrainingConfigError(
                f"sac.ent_coef must be a number or 'auto', got {self.ent_coef!r}"
            )


@dataclass(frozen=True)
class Preset:
    """The hyperparameters of one algorithm on one env (a YAML file under data/presets/).

    Attributes:
        name: the flavour, "sb3" or "spinup" (recorded in every run's config).
        algo: "ppo" or "sac".
        env: the env's short name.
        total_timesteps: training budget (environment steps).
        evaluation: evaluation schedule.
        ppo: PPO hyperparameters (algo "ppo").
        sac: SAC hyperparameters (algo "sac").
    """

    name: str
    algo: str
    env: str
    total_timesteps: int
    evaluation: EvalConfig = field(default_factory=EvalConfig)
    ppo: PPOConfig | None = None
    sac: SACConfig | None = None

    def __post_init__(self) -> None:
        _check_algo_section(self.algo, self.ppo, self.sac, f"preset {self.name!r}")


@dataclass(frozen=True)
class InitFrom:
    """The trained run a run starts from (its parent).

    Attributes:
        folder: the parent's run folder when the run was planned (where its model is read).
        run_id: the parent's identity, `run_id(parent config)`: what the child's own id
            depends on, so moving a results folder changes no id.
    """

    folder: str
    run_id: str


@dataclass(frozen=True)
class RunConfig:
    """Everything that defines one training run (written as config.yaml in its folder).

    Attributes:
        env: env short name (`pendulum`, `docking2d`, `docking3d`).
        algo: `ppo` or `sac`.
        rta: filter name, or "none".
        configuration: training configuration (see `CONFIGURATIONS`).
        seed: training seed.
        preset: preset flavour the hyperparameters come from.
        total_timesteps: training budget (environment steps).
        evaluation: evaluation schedule.
        ppo: PPO hyperparameters (algo "ppo").
        sac: SAC hyperparameters (algo "sac").
        punished: safety reward components added to the learning reward; None means the
            configuration's default (every safety component of the env for the punishing
            configurations, none otherwise). A saved config always holds the resolved tuple.
        rta_profile: filter design profile passed to `rta_ablation.rta.make`.
        torch_threads: torch intra-op threads of the run.
        env_overrides: fields of the env's parameter dataclass to change (train and eval).
            A saved config holds them resolved: the task variant's values, then these.
        task_variant: named set of env parameters (`rta_ablation.envs.TASK_VARIANTS`):
            "act3" (default, `DEFAULT_TASK_VARIANT`: its environments' authors' reward code,
            normalised observations; the reading under which the paper's docking results
            reproduce) or "literal" (the paper's text); see docs/reproduction.md.
        rta_params: filter parameters passed to `rta_ablation.rta.make` (e.g.
            `{admissible: design}`); see docs/rta.md.
        imports: modules imported before any name of the run is resolved (they can register
            envs and filters), again by every process that rebuilds the run (`evaluate`,
            grid workers, the report). Where the run's code is found, not what the run is:
            a grid's run ids leave it out. Not written while empty.
        punishment_scale: factor on every punished safety component in the learning reward
            (the evaluation reward and return are unchanged); only for the punishing
            configurations. Not written while 1 (the paper's level).
        init_from: the run whose trained model this run starts from (see docs/training.md,
            "Retraining"); None: a fresh model. Not written while None.
        checkpoint_every: environment steps between two checkpoints of the running
            training (0: none). A checkpoint is taken at the first rollout boundary at or
            after each multiple (for PPO, a whole number of rollouts), and once more when
            training ends, before the final evaluation. Resuming from one gives the run an
            uninterrupted one gives (docs/training.md, "Checkpoints"), so run ids leave it
            out (`EXECUTION_KEYS`).
    """

    env: str
    algo: str
    rta: str
    configuration: str
    seed: int
    preset: str
    total_timesteps: int
    evaluation: EvalConfig = field(default_factory=EvalConfig)
    ppo: PPOConfig | None = None
    sac: SACConfig | None = None
    punished: tuple[str, ...] | None = None
    rta_profile: str = "paper"
    torch_threads: int = 1
    env_overrides: dict[str, Any] = field(default_factory=dict)
    task_variant: str = DEFAULT_TASK_VARIANT
    rta_params: dict[str, Any] = field(default_factory=dict)
    imports: tuple[str, ...] = field(default=(), metadata={OMITTED_WHEN_EMPTY: True})
    punishment_scale: float = field(
        default=DEFAULT_PUNISHMENT_SCALE, metadata={OMITTED_WHEN_DEFAULT: True}
    )
    init_from: InitFrom | None = field(default=None, metadata={OMITTED_WHEN_EMPTY: True})
    checkpoint_every: int = DEFAULT_CHECKPOINT_EVERY

    def __post_init__(self) -> None:
        check_seed("run: seed", self.seed)
        if not (
            isinstance(self.checkpoint_every, int)
            and not isinstance(self.checkpoint_every, bool)
            and self.checkpoint_every >= 0
        ):
            raise TrainingConfigError(
                f"run: checkpoint_every must be an int >= 0 (0: no checkpoints), got "
                f"{self.checkpoint_every!r}"
            )
        check_punishment_scale("run: punishment_scale", self.punishment_scale)
        from rta_ablation.rta.designs import PROFILES

        if self.rta_profile not in PROFILES:
            raise TrainingConfigError(
                f"run: rta_profile must be one of {list(PROFILES)}, got {self.rta_profile!r}"
            )
        _positive_int("run", "total_timesteps", self.total_timesteps)
        _positive_int("run", "torch_threads", self.torch_threads)
        _check_algo_section(self.algo, self.ppo, self.sac, "run")

    @property
    def rollout_length(self) -> int:
        """Steps SB3 collects between two training phases: PPO's `n_steps`, SAC's
        `train_freq` (a resolved config has its algorithm's section)."""
        if self.algo == "ppo":
            assert self.ppo is not None
            return self.ppo.n_steps
        assert self.sac is not None
        return self.sac.train_freq

    @property
    def trained_timesteps(self) -> int:
        """The steps a training takes: SB3 trains whole rollouts, so the budget rounded up
        to a multiple of `rollout_length`."""
        rollout = self.rollout_length
        return math.ceil(self.total_timesteps / rollout) * rollout

    @property
    def run_name(self) -> str:
        """Default folder name of the run (with its punishment level when not 1 and its
        parent's run id when it starts from one)."""
        name = (
            f"{self.env}_{self.algo}_{self.rta}_{self.configuration}_{self.preset}_seed{self.seed}"
        )
        if self.punishment_scale != DEFAULT_PUNISHMENT_SCALE:
            name += f"_punish{self.punishment_scale:g}"
        if self.init_from is not None:
            name += f"_from{self.init_from.run_id}"
        return file_label(name)


EXECUTION_KEYS: tuple[str, ...] = (
    "evaluation.batched",
    "evaluation.vectorised",
    "checkpoint_every",
)
"""Dotted keys of a run config that choose how a run is computed, never what: its rows are
byte-identical for every value (tested). Run and training ids leave them out, so changing
one still resumes a results folder."""


def identity_dict(config: RunConfig) -> dict[str, Any]:
    """`to_dict(config)` without the `EXECUTION_KEYS` and `imports`, and with the parent
    (`init_from`) as its run id alone: what identifies a run.

    `imports` say where a run's code is found, and a parent's folder where its model is
    found, not what the run is: listing a module or moving a results folder keeps every
    id."""
    data: dict[str, Any] = to_dict(config)
    data.pop("imports", None)
    if config.init_from is not None:
        data["init_from"] = {"run_id": config.init_from.run_id}
    for key in EXECUTION_KEYS:
        *sections, name = key.split(".")
        node = data
        for section in sections:
            node = node[section]
        node.pop(name, None)
    return data


def stable_hash(data: Any) -> str:
    """12 hex digits of SHA-256 over the canonical JSON form of `data`."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:12]


def run_id(config: RunConfig) -> str:
    """The stable id of a resolved run: the hash of its `identity_dict` (a grid's run id)."""
    return stable_hash(identity_dict(config))


MAX_SEED = 2**32 - 1
"""Largest training seed: NumPy, Gymnasium and PyTorch take seeds in [0, 2**32 − 1]."""


def check_seed(where: str, seed: object) -> int:
    """A training seed: an integer in [0, `MAX_SEED`].

    Args:
        where: what the seed belongs to, for the message (e.g. "run: seed", "--seed").
        seed: the value to check.

    Raises:
        TrainingConfigError: not an integer, or out of range.
    """
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise TrainingConfigError(
            f"{where} must be an integer in [0, 2**32 - 1 = {MAX_SEED}], got {seed!r}"
        )
    return seed


def check_punishment_scale(where: str, scale: object) -> float:
    """A punishment level: a finite number > 0.

    Args:
        where: what the level belongs to, for the message.
        scale: the value to check.

    Raises:
        TrainingConfigError: not a number, not finite, or not positive.
    """
    if (
        isinstance(scale, bool)
        or not isinstance(scale, (int, float))
        or not math.isfinite(scale)
        or scale <= 0
    ):
        raise TrainingConfigError(f"{where} must be a finite number > 0, got {scale!r}")
    return float(scale)


def check_noise_names(settings: Sequence[NoiseConfig], where: str) -> None:
    """Raise TrainingConfigError when two noise settings share a name (their rows could
    not be told apart)."""
    names = [s.name for s in settings]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise TrainingConfigError(
            f"{where}: repeated noise name(s) {repeated}; give the settings distinct labels"
        )


def parse_noise(value: Any, where: str = "noise") -> tuple[NoiseConfig, ...]:
    """Noise settings from plain data (YAML): one setting's mapping, a list of them, or a
    mapping `{noise: [...]}` holding the list.

    Raises:
        TrainingConfigError: anything else, an unknown key (naming the valid ones), a bad
            value or two settings of one name.
    """
    if isinstance(value, Mapping) and list(value) == ["noise"]:
        value = value["noise"]
    items = value if isinstance(value, list) else [value]
    if not items or not all(isinstance(item, Mapping) for item in items):
        raise TrainingConfigError(
            f"{where} must be a noise setting (a mapping of {_NOISE_KEYS}) or a non-empty "
            f"list of them, got {value!r}"
        )
    settings = tuple(from_dict(NoiseConfig, item, f"{where}[{i}]") for i, item in enumerate(items))
    check_noise_names(settings, where)
    return settings


_NOISE_KEYS = [f.name for f in dataclasses.fields(NoiseConfig)]


def _check_algo_section(algo: str, ppo: object, sac: object, where: str) -> None:
    if algo == "ppo" and (ppo is None or sac is not None):
        raise TrainingConfigError(f"{where}: algo 'ppo' needs a `ppo` section and no `sac`")
    if algo == "sac" and (sac is None or ppo is not None):
        raise TrainingConfigError(f"{where}: algo 'sac' needs a `sac` section and no `ppo`")


# --- dict / YAML conversion -------------------------------------------------------------

"""stable-baselines3 internals for transition rewriting and the Spinning Up variants.

(The lean SAC gradient update, `lean_sac`, is the only other user of SB3's internals.) SB3 is
pinned to 2.9.*; the layer relies on these facts of that version, which the tests in
tests/training/ check by inspecting the buffers:

- `OnPolicyAlgorithm.collect_rollouts` calls `env.step`, then `callback.on_step()` with the
  rollout's local variables (`rewards`, `infos`, `actions`), then adds the time-limit
  bootstrap to `rewards` and passes those same objects to `rollout_buffer.add` at index
  `rollout_buffer.pos`; in-place edits made in `on_step` are what gets stored. The policy
  does not change during a rollout, and `callback.on_rollout_end()` runs after the last
  `add` and `compute_returns_and_advantage` (which reads no log-probabilities) and before
  `train()`.
- `OffPolicyAlgorithm.collect_rollouts` calls `env.step`, then `callback.on_step()`, then
  `_store_transition(replay_buffer, buffer_actions, new_obs, rewards, dones, infos)`;
  `buffer_actions` are the actions scaled to the policy's [-1, 1] space.
  `_store_transition` makes exactly one `replay_buffer.add(obs, next_obs, buffer_actions,
  rewards, dones, infos)` call per step with those same `infos` (and the terminal
  observation as `next_obs` of a finished episode); `ReplayBuffer.add` writes row `pos`,
  reads `TimeLimit.truncated` from the infos into `timeouts`, and advances `pos`.
- `OffPolicyAlgorithm._sample_action(learning_starts, ...)` draws uniform random actions
  while `num_timesteps < learning_starts`.
- `DummyVecEnv` keeps its per-env results in `buf_rews`, `buf_dones`, `buf_infos` and
  `reset_infos` and saves observations with `_save_obs`.
- `RolloutBuffer.compute_returns_and_advantage` fills `advantages` and `returns` from
  `rewards`, `values` and `episode_starts` before `train()` reads them.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.buffers import ReplayBuffer, RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import DummyVecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

_ON_POLICY_LOCALS = ("rewards", "infos", "actions")
_OFF_POLICY_LOCALS = ("rewards", "infos", "buffer_actions")

ESTIMATED_KEY = "estimated_transition"
"""Info key under which `TransitionRewriter` hands a step's estimated transition to
`EstimatedTransitionReplayBuffer`."""


class EstimatedTransition(NamedTuple):
    """The second transition of an intervening step in the `nsa` configuration.

    Its observation is the step's own. Attributes:
        next_obs: the observation of the state the filter predicts for the desired action.
        action: the agent's desired action in the policy's [-1, 1] space, as SB3 would have
            stored it.
        reward: the learning reward (the configuration's components) of the predicted
            transition.
        done: the predicted transition ends the episode (terminated or truncated).
        timeout: it ends it by the time limit only (SB3 bootstraps such a transition).
    """

    next_obs: np.ndarray
    action: np.ndarray
    reward: float
    done: bool
    timeout: bool


class TransitionRewriter(BaseCallback):
    """Rewrite each transition's learning reward and, optionally, its action before storage.

    The learning reward of a step is the sum of `components` taken from that step's
    `info["reward_components"]` (the env's returned reward stays the evaluation reward).
    With `corrected_action`, on a step where `info["rta"]["intervened"]`, the stored action
    becomes the executed `info["rta"]["u_actual"]`: for SAC rescaled into the policy's
    [-1, 1] action space; for PPO with its log-probability under the collecting policy,
    recomputed for all corrected steps in one batch at the end of the rollout (the stored
    value V(o) does not depend on the action and stays).

    With `estimated` (off-policy only), on an intervening step whose `info["rta"]` holds a
    `predicted` transition (`RTAWrapper(..., predict=True)`), it also attaches an
    `EstimatedTransition` to the info under `ESTIMATED_KEY`: the agent's own buffer action
    (before any correction), the learning reward of the predicted reward components, and the
    predicted observation and episode end. The model's replay buffer must be an
    `EstimatedTransitionReplayBuffer`, which stores it after the step's own transition.

    Args:
        components: reward component names summed into the learning reward.
        corrected_action: store the executed action on intervening steps.
        scales: factor of a component in that sum (the punishment level of the punished
            safety components); a component not named keeps factor 1.
        estimated: attach the estimated transition of intervening steps.
    """

    def __init__(
        self,
        components: tuple[str, ...],
        corrected_action: bool,
        scales: Mapping[str, float] | None = None,
        estimated: bool = False,
    ) -> None:
        super().__init__(verbose=0)
        scales = dict(scales or {})
        unknown = sorted(set(scales) - set(components))
        if unknown:
            raise ValueError(f"scales name components {unknown} not among {list(components)}")
        self.components = components
        self.corrected_action = corrected_action
        # Multiplying by 1.0 is exact, so unscaled runs learn from bitwise the same rewards.
        self._weighted = tuple((name, float(scales.get(name, 1.0))) for name in components)
        self.estimated = estimated
        self._on_policy = False
        self._checked = False
        self._corrected: list[tuple[int, int]] = []

    def _init_callback(self) -> None:
        if isinstance(self.model, OnPolicyAlgorithm):
            policy = self.model.policy
            if not isinstance(policy, ActorCriticPolicy) or policy.squash_output:
                raise TypeError(
                    "TransitionRewriter supports on-policy algorithms with an unsquashed "
                    f"ActorCriticPolicy, got {type(policy).__name__}"
                )
            self._on_policy = True
        elif isinstance(self.model, OffPolicyAlgorithm):
            self._on_policy = False
        else:
            raise TypeError(f"unsupported algorithm {type(self.model).__name__}")
        if self.estimated and not isinstance(
            getattr(self.model, "replay_buffer", None), EstimatedTransitionReplayBuffer
        ):
            raise TypeError(
                "estimated transitions need an off-policy model whose replay buffer is an "
                f"EstimatedTransitionReplayBuffer, got {type(self.model).__name__}"
            )

    def _check_locals(self) -> None:
        expected = _ON_POLICY_LOCALS if self._on_policy else _OFF_POLICY_LOCALS
        missing = [name for name in expected if name not in self.locals]
        if missing:
            raise RuntimeError(
                f"stable-baselines3 rollout locals {missing} not found; the transition "
                "rewriting layer needs stable-baselines3 2.9.*"
            )
        self._checked = True

    def _on_step(self) -> bool:
        if not self._checked:
            self._check_locals()
        loc = self.locals
        rewards: np.ndarray = loc["rewards"]
        infos: list[dict[str, Any]] = loc["infos"]
        weighted = self._weighted
        for i, info in enumerate(infos):
            values = info["reward_components"]
            total = 0.0
            for name, weight in weighted:
                total += weight * values[name]
            rewards[i] = total
        if self.estimated:
            self._attach_estimates(infos)
        if self.corrected_action:
            rows = [i for i, info in enumerate(infos) if info["rta"]["intervened"]]
            if rows:
                u_actual = np.stack([infos[i]["rta"]["u_actual"] for i in rows])
                if self._on_policy:
                    self._correct_on_policy(rows, u_actual)
                else:
                    self._correct_off_policy(rows, u_actual)
        return True

    def _attach_estimates(self, infos: list[dict[str, Any]]) -> None:
        buffer_actions: np.ndarray = self.locals["buffer_actions"]
        for i, info in enumerate(infos):
            predicted = info["rta"].get("predicted") if info["rta"]["intervened"] else None
            if predicted is None:
                continue
            values = predicted.reward_components
            total = 0.0
            for name, weight in self._weighted:
                total += weight * values[name]
            info[ESTIMATED_KEY] = EstimatedTransition(
                next_obs=np.asarray(predicted.observation),
                action=buffer_actions[i].copy(),
                reward=total,
                done=predicted.terminated or predicted.truncated,
                timeout=predicted.truncated and not predicted.terminated,
            )

    def _correct_on_policy(self, rows: list[int], u_actual: np.ndarray) -> None:
        actions: np.ndarray = self.locals["actions"]
        actions[rows] = u_actual
        assert isinstance(self.model, OnPolicyAlgorithm)
        step = self.model.rollout_buffer.pos
        self._corrected.extend((step, env) for env in rows)

    def _on_rollout_start(self) -> None:
        self._corrected.clear()

    def _on_rollout_end(self) -> None:
        if not self._corrected:
            return
        assert isinstance(self.model, OnPolicyAlgorithm)
        buffer = self.model.rollout_buffer
        policy = self.model.policy
        steps = np.array([s for s, _ in self._corrected])
        envs = np.array([e for _, e in self._corrected])
        obs = th.as_tensor(buffer.observations[steps, envs], device=policy.device)
        actions = th.as_tensor(buffer.actions[steps, envs], device=policy.device)
        with th.no_grad():
            log_prob = policy.get_distribution(obs).log_prob(actions)
        buffer.log_probs[steps, envs] = log_prob.cpu().numpy()
        self._corrected.clear()

    def _correct_off_policy(self, rows: list[int], u_actual: np.ndarray) -> None:
        buffer_actions: np.ndarray = self.locals["buffer_actions"]
        buffer_actions[rows] = self.model.policy.scale_action(u_actual)


class EstimatedTransitionReplayBuffer(ReplayBuffer):
    """SB3's replay buffer that also stores a step's estimated transition (`nsa`).

    `add` stores the step's transition as SB3 does; when the step's info holds an
    `EstimatedTransition` (under `ESTIMATED_KEY`, attached by `TransitionRewriter`), a
    second row follows: the same observation, the estimated action, reward, next
    observation and done, its `timeouts` entry set for a time-limit end. Each such step
    thus takes two rows of the capacity `buffer_size`. Sampling is SB3's.

    Args:
        *args: as `ReplayBuffer`.
        **kwargs: as `ReplayBuffer`; `optimize_memory_usage` must stay False (an estimated
            transition's next observation is not the following row's observation) and
            `n_envs` 1 (a row holds every env's transition of one step).

    Attributes:
        estimated_count: estimated transitions stored so far.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if self.optimize_memory_usage:
            raise ValueError(
                "EstimatedTransitionReplayBuffer needs optimize_memory_usage=False: an "
                "estimated transition's next observation is its own"
            )
        if self.n_envs != 1:
            raise ValueError(
                f"EstimatedTransitionReplayBuffer stores one env's transitions, got "
                f"n_envs={self.n_envs}"
            )
        self.estimated_count = 0

    def add(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        super().add(obs, next_obs, action, reward, done, infos)
        estimate: EstimatedTransition | None = infos[0].get(ESTIMATED_KEY)
        if estimate is None:
            return
        super().add(
            obs,
            estimate.next_obs[None],
            estimate.action[None],
            np.array([estimate.reward]),
            np.array([estimate.done]),
            [{"TimeLimit.truncated": estimate.timeout}],
        )
        self.estimated_count += 1


class SharedInfoDummyVecEnv(DummyVecEnv):
    """`DummyVecEnv` that passes each step's info dicts on without deep-copying them.

    SB3 deep-copies the infos on every step; with the RTA's per-step info that copy is a
    sizeable share of a training step. Every env step returns a new info dict (the envs and
    the RTA wrapper of this package do), so a new list holding those dicts is enough.
    Semantics are otherwise SB3's: `TimeLimit.truncated`, `terminal_observation`, auto-reset.
    """

    def step_wait(self) -> VecEnvStepReturn:
        for i, env in enumerate(self.envs):
            obs, reward, terminated, truncated, info = env.step(self.actions[i])
            self.buf_rews[i] = reward
            done = terminated or truncated
            self.buf_dones[i] = done
            info["TimeLimit.truncated"] = truncated and not terminated
            if done:
                info["terminal_observation"] = obs
                obs, self.reset_infos[i] = env.reset()
            self.buf_infos[i] = info
            self._save_obs(i, obs)
        return (
            self._obs_from_buf(),
            np.copy(self.buf_rews),
            np.copy(self.buf_dones),
            list(self.buf_infos),
        )


class RewardToGoRolloutBuffer(RolloutBuffer):
    """Rollout buffer whose value targets are Spinning Up's discounted rewards-to-go.

    Advantages stay GAE(λ). The return of step t is r_t + γ·r_{t+1} + … to the end of its
    episode, bootstrapped with V(s) where the rollout cuts an episode; a time-limit
    truncation is already bootstrapped inside r_t by the algorithm.
    """

    def compute_returns_and_advantage(self, last_values: th.Tensor, dones: np.ndarray) -> None:
        super().compute_returns_and_advantage(last_values, dones)
        last = last_values.clone().cpu().numpy().flatten()
        running = last * (1.0 - dones.astype(np.float32))
        returns = np.empty_like(self.rewards)
        for step in reversed(range(self.buffer_size)):
            if step < self.buffer_size - 1:
                running = running * (1.0 - self.episode_starts[step + 1])
            running = self.rewards[step] + self.gamma * running
            returns[step] = running
        self.returns = returns


class SpinupPPO(PPO):
    """PPO with Spinning Up's update: separate actor/critic optimizers, critic kept training.

    Each update runs up to `n_epochs` full-batch actor steps, stopping before the step at
    which mean(log π_old − log π) > 1.5 × `target_kl`, then always `n_epochs` full-batch
    critic steps on the mean squared error to the rewards-to-go. Adam with PyTorch's
    default ε; no gradient clipping, no entropy bonus.

    Args:
        *args: as `PPO`.
        critic_learning_rate: learning rate of the critic (the actor uses `learning_rate`).
        **kwargs: as `PPO`.
    """

    def __init__(self, *args: Any, critic_learning_rate: float = 1e-3, **kwargs: Any) -> None:
        self.critic_learning_rate = critic_learning_rate
        kwargs.setdefault("rollout_buffer_class", RewardToGoRolloutBuffer)
        super().__init__(*args, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        policy = self.policy
        actor = [
            *policy.mlp_extractor.policy_net.parameters(),
            *policy.action_net.parameters(),
            policy.log_std,
        ]
        critic = [*policy.mlp_extractor.value_net.parameters(), *policy.value_net.parameters()]
        split = {id(p) for p in actor} | {id(p) for p in critic}
        if split != {id(p) for p in policy.parameters()} or len(split) != len(actor) + len(critic):
            raise TypeError("SpinupPPO needs separate actor and critic networks (no sharing)")
        self.actor_optimizer = th.optim.Adam(actor, lr=self.lr_schedule(1.0))
        self.critic_optimizer = th.optim.Adam(critic, lr=self.critic_learning_rate)

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, other = super()._get_torch_save_params()
        return [*state_dicts, "actor_optimizer", "critic_optimizer"], other

    def train(self) -> None:
        self.policy.set_training_mode(True)
        clip_range = float(self.clip_range(self._current_progress_remaining))  # type: ignore[operator]
        data = next(self.rollout_buffer.get(batch_size=None))
        obs, actions = data.observations, data.actions
        old_log_prob, returns = data.old_log_prob, data.returns
        advantages = data.advantages
        if self.normalize_advantage:
            advantages = (advantages - advantages.mean()) / (advantages.std(unbiased=False) + 1e-8)

        kl = 0.0
        actor_steps = 0
        policy_loss = th.zeros(())
        for _ in range(self.n_epochs):
            log_prob = self.policy.get_distribution(obs).log_prob(actions)
            ratio = th.exp(log_prob - old_log_prob)
            clipped = th.clamp(ratio, 1.0 - clip_range, 1.0 + clip_range) * advantages
            policy_loss = -th.min(ratio * advantages, clipped).mean()
            kl = float((old_log_prob - log_prob).mean().detach())
            if self.target_kl is not None and kl > 1.5 * self.target_kl:
                break
            self.actor_optimizer.zero_grad()
            policy_loss.backward()
            self.actor_optimizer.step()
            actor_steps += 1

        value_loss = th.zeros(())
        for _ in range(self.n_epochs):
            values = self.policy.predict_values(obs).flatten()
            value_loss = ((values - returns) ** 2).mean()
            self.critic_optimizer.zero_grad()
            value_loss.backward()
            self.critic_optimizer.step()

        self._n_updates += self.n_epochs
        self.logger.record("train/policy_gradient_loss", policy_loss.item())
        self.logger.record("train/value_loss", value_loss.item())
        self.logger.record("train/approx_kl", kl)
        self.logger.record("train/actor_steps", actor_steps)
        self.logger.record("train/std", th.exp(self.policy.log_std).mean().item())
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")


class StartStepsSAC(SAC):
    """SAC whose uniform-random warm-up lasts `start_steps`, independent of `learning_starts`.

    Args:
        *args: as `SAC`.
        start_steps: number of first environment steps with uniform random actions.
        **kwargs: as `SAC`.
    """

    def __init__(self, *args: Any, start_steps: int = 0, **kwargs: Any) -> None:
        self.start_steps = start_steps
        super().__init__(*args, **kwargs)

    def _sample_action(
        self, learning_starts: int, action_noise: Any = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        return super()._sample_action(self.start_steps, action_noise, n_envs)


_LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))

_LayerPlan = tuple[tuple[str, Any], ...]


def _layer_plan(net: th.nn.Sequential) -> _LayerPlan:
    """The steps of an MLP of `Linear`, `Tanh` and `ReLU` modules, for `_run_layers`.

    A linear step holds the layer's weight and bias parameters themselves (fetching them
    through the module on every call costs more than a small layer's product); optimizers
    and `load_state_dict` update them in place, so the plan stays current.
    """
    steps: list[tuple[str, Any]] = []
    for module in net:
        if isinstance(module, th.nn.Linear):
            steps.append(("linear", (module.weight, module.bias)))
        else:
            steps.append(("tanh" if isinstance(module, th.nn.Tanh) else "relu", None))
    return tuple(steps)


def _run_layers(steps: _LayerPlan, x: th.Tensor) -> th.Tensor:
    """The operations the modules' forward passes run (`F.linear`, `tanh`, `relu`)."""
    for kind, params in steps:
        if kind == "linear":
            x = th.nn.functional.linear(x, *params)
        elif kind == "tanh":
            x = th.tanh(x)
        else:
            x = th.relu(x)
    return x


def _plain_mlp(net: th.nn.Sequential) -> bool:
    """Whether `net` holds only the modules `_layer_plan` knows."""
    return all(isinstance(m, (th.nn.Linear, th.nn.Tanh, th.nn.ReLU)) for m in net)


def lean_forward_eligible(policy: Any) -> bool:
    """Whether `install_lean_forward` can replace this policy's rollout forward pass.

    Only SB3's plain MLP actor-critic qualifies: a flatten feature extractor shared by actor
    and critic, `Linear`/`Tanh`/`ReLU` layers, a diagonal Gaussian without gSDE.
    """
    from stable_baselines3.common.distributions import DiagGaussianDistribution
    from stable_baselines3.common.preprocessing import is_image_space
    from stable_baselines3.common.torch_layers import FlattenExtractor

    if type(policy) is not ActorCriticPolicy:
        return False
    return (
        isinstance(policy.features_extractor, FlattenExtractor)
        and policy.share_features_extractor
        and isinstance(policy.action_dist, DiagGaussianDistribution)
        and not policy.use_sde
        and isinstance(policy.action_net, th.nn.Linear)
        and isinstance(policy.value_net, th.nn.Linear)
        and _plain_mlp(policy.mlp_extractor.policy_net)
        and _plain_mlp(policy.mlp_extractor.value_net)
        and isinstance(policy.observation_space, gym.spaces.Box)
        and not is_image_space(policy.observation_space)
    )


def install_lean_forward(policy: Any) -> bool:
    """Replace the policy's `forward` (used only to collect rollouts) by a lean one.

    The lean pass runs the same tensor operations in the same order as SB3's
    `ActorCriticPolicy.forward` with a `DiagGaussianDistribution` (`F.linear` for each
    `Linear`, the same activation, `Normal.rsample`'s ε·σ + μ from one `normal_()` draw,
    `Normal.log_prob` summed over the action dimensions), so its actions, values, log
    probabilities and random stream are bitwise the same; it only skips the module-call and
    distribution-object overhead. Returns False (and changes nothing) for other policies.
    """
    if not lean_forward_eligible(policy):
        return False
    actor = _layer_plan(policy.mlp_extractor.policy_net)
    critic = _layer_plan(policy.mlp_extractor.value_net)
    action_net, value_net = policy.action_net, policy.value_net
    shape = policy.action_space.shape

    def forward(
        obs: th.Tensor, deterministic: bool = False
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        features = obs.float().flatten(1)
        latent_pi = _run_layers(actor, features)
        latent_vf = _run_layers(critic, features)
        values = th.nn.functional.linear(latent_vf, value_net.weight, value_net.bias)
        mean = th.nn.functional.linear(latent_pi, action_net.weight, action_net.bias)
        std = th.ones_like(mean) * policy.log_std.exp()
        if deterministic:
            actions = mean
        else:
            eps = th.empty(mean.shape, dtype=mean.dtype, device=mean.device).normal_()
            actions = mean + eps * std
        log_prob = -((actions - mean) ** 2) / (2 * std**2) - std.log() - _LOG_SQRT_2PI
        log_prob = log_prob.sum(dim=1) if log_prob.dim() > 1 else log_prob.sum()
        return actions.reshape((-1, *shape)), values, log_prob

    policy.forward = forward
    return True


def lean_sac_actor_eligible(policy: Any) -> bool:
    """Whether `deterministic_actor` has a lean pass for this SAC policy: SB3's plain MLP
    actor (a flatten feature extractor, `Linear`/`Tanh`/`ReLU` layers, a linear mean head, a
    squashed diagonal Gaussian without gSDE)."""
    from stable_baselines3.common.distributions import SquashedDiagGaussianDistribution
    from stable_baselines3.common.preprocessing import is_image_space
    from stable_baselines3.common.torch_layers import FlattenExtractor
    from stable_baselines3.sac.policies import SACPolicy

    if type(policy) is not SACPolicy:
        return False
    actor = policy.actor
    return (
        isinstance(actor.features_extractor, FlattenExtractor)
        and not actor.use_sde
        and isinstance(actor.action_dist, SquashedDiagGaussianDistribution)
        and isinstance(actor.mu, th.nn.Linear)
        and _plain_mlp(actor.latent_pi)
        and isinstance(policy.observation_space, gym.spaces.Box)
        and not is_image_space(policy.observation_space)
    )


def _deterministic_parts(policy: Any) -> tuple[th.nn.Sequential, th.nn.Linear, bool] | None:
    """(hidden layers, mean head, tanh-squashed) of a policy with a lean deterministic pass:
    SB3's plain MLP PPO (`lean_forward_eligible`) or SAC (`lean_sac_actor_eligible`)."""
    if lean_forward_eligible(policy):
        return policy.mlp_extractor.policy_net, policy.action_net, False
    if lean_sac_actor_eligible(policy):
        return policy.actor.latent_pi, policy.actor.mu, True
    return None


def deterministic_actor(policy: Any) -> Callable[[th.Tensor], th.Tensor] | None:
    """A lean `policy._predict(obs, deterministic=True)` for SB3's plain MLP policies.

    The returned function runs the same tensor operations in the same order as SB3's
    deterministic prediction (the Box observation as float and flattened, `F.linear` for
    each `Linear`, the same activations; PPO: the Gaussian's mean; SAC: tanh of the squashed
    Gaussian's mean, its unused log-std head skipped), so on the same observation tensor it
    gives bitwise the same action; it only skips the module-call and distribution-object
    overhead. Returns None for other policies (see `lean_forward_eligible`,
    `lean_sac_actor_eligible`).
    """
    parts = _deterministic_parts(policy)
    if parts is None:
        return None
    net, head, squash = parts
    layers = _layer_plan(net)
    weight, bias = head.weight, head.bias

    def actor(obs: th.Tensor) -> th.Tensor:
        latent = _run_layers(layers, obs.float().flatten(1))
        mean = th.nn.functional.linear(latent, weight, bias)
        return th.tanh(mean) if squash else mean

    return actor


def deterministic_rows(policy: Any) -> Callable[[th.Tensor], th.Tensor] | None:
    """`deterministic_actor` for a batch of feature rows, each row computed on its own.

    Takes the (N, features) float tensor of N flattened observations and returns the
    (N, action) tensor whose row i is bitwise `deterministic_actor(policy)` of row i alone:
    a one-row `F.linear` is MKL's matrix-vector product, so each layer is that product
    (`addmv` of the bias, the weight and the row), the rows' products of a layer stacked
    and its activation applied to them in place (elementwise: each row's value is the one
    it has alone). It only skips the per-call work around the products. Returns None where
    `deterministic_actor` does, or when a layer has no bias.
    """
    plans = _mean_plans(policy)
    if plans is None:
        return None
    hidden, mean, squash = plans
    plan = hidden + mean + ((("tanh", None),) if squash else ())
    return functools.partial(_run_rows, plan)


def _mean_plans(policy: Any) -> tuple[_RowPlan, _RowPlan, bool] | None:
    """`_row_plan`s of the hidden layers and of the mean head of `_deterministic_parts`,
    and whether the policy squashes; None where either has no row plan."""
    parts = _deterministic_parts(policy)
    if parts is None:
        return None
    net, head, squash = parts
    hidden = _row_plan(net)
    mean = _row_plan(th.nn.Sequential(head))
    if hidden is None or mean is None:
        return None
    return hidden, mean, squash


def gaussian_rows(policy: Any) -> Callable[[th.Tensor], tuple[th.Tensor, th.Tensor]] | None:
    """The mean and standard deviation of the policy's Gaussian for a batch of feature rows,
    each row computed on its own, as `deterministic_rows` computes its actions.

    Row i is bitwise what SB3's modules give for row i alone: SAC's
    `actor.get_action_dist_params` (the log-std head's output clamped to SB3's bounds,
    then exponentiated), PPO's `get_distribution` (the action head's mean, and the scale
    `ones_like(mean) * exp(log_std)`). Returns None where `deterministic_rows` does, or for
    a SAC actor whose log-std head is not one biased `Linear`.
    """
    plans = _mean_plans(policy)
    if plans is None:
        return None
    hidden, mean_plan, squash = plans
    if squash:
        log_std_head = policy.actor.log_std
        if not isinstance(log_std_head, th.nn.Linear):
            return None
        log_std_plan = _row_plan(th.nn.Sequential(log_std_head))
        if log_std_plan is None:
            return None
        return _gaussian(_run_rows, hidden, mean_plan, log_std_plan, None)
    return _gaussian(_run_rows, hidden, mean_plan, None, policy.log_std)


def _gaussian(
    run: Callable[[Any, th.Tensor], th.Tensor],
    hidden: Any,
    mean: Any,
    log_std_head: Any,
    log_std: th.Tensor | None,
) -> Callable[[th.Tensor], tuple[th.Tensor, th.Tensor]]:
    """The Gaussian's mean and standard deviation through `run` of the layer plans: SAC's
    (`log_std_head` given: its output clamped to SB3's bounds, then exponentiated) or
    PPO's (the scale `ones_like(mean) * exp(log_std)`)."""
    from stable_baselines3.sac.policies import LOG_STD_MAX, LOG_STD_MIN

    if log_std_head is not None:

        def sac(features: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
            latent = run(hidden, features)
            log_stds = th.clamp(run(log_std_head, latent), LOG_STD_MIN, LOG_STD_MAX)
            return run(mean, latent), log_stds.exp()

        return sac
    assert log_std is not None

    def ppo(features: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        means = run(mean, run(hidden, features))
        return means, th.ones_like(means) * log_std.exp()

    return ppo


_RowPlan = tuple[tuple[str, Any], ...]


def _row_plan(net: th.nn.Sequential) -> _RowPlan | None:
    """`_layer_plan` of an MLP for `_run_rows` (each linear step's (bias, weight)); None when
    a layer has no bias or the first module is not a `Linear`."""
    layers = _layer_plan(net)
    if not layers or layers[0][0] != "linear":
        return None
    if any(kind == "linear" and params[1] is None for kind, params in layers):
        return None
    return tuple((kind, params[::-1] if params is not None else None) for kind, params in layers)


def _run_rows(plan: _RowPlan, features: th.Tensor) -> th.Tensor:
    """The plan on each row alone, layer by layer: each row's product with the batch-1
    kernel (`addmv`, or the stacked product `stacked_rows` where `stacked_is_exact` finds
    it bitwise the same), the activation (elementwise, so the same per row) once over the
    stacked fresh products."""
    x = features
    for kind, params in plan:
        if kind == "linear":
            bias, weight = params
            size_out, size_in = weight.shape
            if weight.is_contiguous() and stacked_is_exact(size_in, size_out, len(x)):
                x = stacked_rows(bias, weight, x)
            else:
                x = th.stack([th.addmv(bias, weight, row) for row in x.unbind(0)])
        elif kind == "tanh":
            x = x.tanh_()
        else:
            x = x.relu_()
    return x


def stacked_rows(bias: th.Tensor, weight: th.Tensor, rows: th.Tensor) -> th.Tensor:
    """`addmv(bias, weight, row)` for each row of `rows` (n × in) in one call: a batched
    product of n one-row matrices with the same (out × in) weight and bias, no copy of
    either (`baddbmm` of stride-0 views). MKL hands each one-row product to its
    matrix-vector kernel for most layer shapes, so each row is then bitwise the row's
    `addmv`; `stacked_is_exact` checks it per shape."""
    n, size = rows.shape
    out_size = weight.shape[0]
    return th.baddbmm(
        bias.expand(n, 1, out_size),
        rows.contiguous().unsqueeze(1),
        weight.t().expand(n, size, out_size),
    ).squeeze(1)


_STACKED_EXACT: dict[tuple[int, int, int, int], bool] = {}
"""`stacked_is_exact`'s findings, per (in, out, rows, torch threads)."""


def stacked_is_exact(size_in: int, size_out: int, n: int) -> bool:
    """Whether `stacked_rows` of n rows through an (out × in) float32 layer gives bitwise
    each row's `addmv`, on this machine and thread count: checked once per shape, on random
    rows, weights and biases from a generator of its own (torch's global stream is not
    touched). The kernel MKL picks depends on the shape (on one AVX-512 CPU, 64 → 64 and
    4 → 64 layers are exact, 64 → 2 and 6 → 64 are not), not on the values, so the shapes
    that fail keep the row-by-row products."""
    key = (size_in, size_out, n, th.get_num_threads())
    found = _STACKED_EXACT.get(key)
    if found is None:
        generator = th.Generator().manual_seed(0x5EED)
        weight = th.randn(size_out, size_in, generator=generator)
        bias = th.randn(size_out, generator=generator)
        rows = th.randn(n, size_in, generator=generator) * 4.0
        with th.no_grad():
            expected = th.stack([th.addmv(bias, weight, row) for row in rows.unbind(0)])
            found = bool(th.equal(stacked_rows(bias, weight, rows), expected))
        _STACKED_EXACT[key] = found
    return found


_StackedLayer = tuple[str, Any]


def _stack_plans(plans: list[_RowPlan]) -> tuple[_StackedLayer, ...] | None:
    """The layers of K `_row_plan`s of one architecture as stacked parameters for
    `_run_stacked`: per linear step (biases K × 1 × out, weights K × in × out), copies taken
    now; None when the plans' steps or shapes differ."""
    first = plans[0]
    if any(len(plan) != len(first) for plan in plans):
        return None
    layers: list[_StackedLayer] = []
    for j, (kind, params) in enumerate(first):
        if any(plan[j][0] != kind for plan in plans):
            return None
        if kind != "linear":
            layers.append((kind, None))
            continue
        shape = params[1].shape
        if any(plan[j][1][1].shape != shape for plan in plans):
            return None
        with th.no_grad():
            bias = th.stack([plan[j][1][0] for plan in plans]).unsqueeze(1)
            weight = th.stack([plan[j][1][1] for plan in plans]).transpose(1, 2).contiguous()
        layers.append((kind, (bias, weight)))
    return tuple(layers)


def _run_stacked(layers: tuple[_StackedLayer, ...], x: th.Tensor) -> th.Tensor:
    """`_stack_plans`' layers on a K × rows × in stack: one batched product per layer for
    all K policies (`baddbmm`), the activations in place over it."""
    for kind, params in layers:
        if kind == "linear":
            x = th.baddbmm(params[0], x, params[1])
        elif kind == "tanh":
            x = x.tanh_()
        else:
            x = x.relu_()
    return x


def stacked_actions(policies: list[Any]) -> Callable[[th.Tensor], th.Tensor] | None:
    """The deterministic actions (before SB3's clipping or unscaling) of K policies of one
    architecture in one forward pass: takes a K × rows × features float tensor, policy k's
    rows in its k-th slice, and returns the K × rows × action tensor.

    The policies' parameters are copied when this is called (a snapshot: call it again
    after they change). Each layer is one batched product for all K policies, so an action
    is `deterministic_actor`'s up to rounding, not bitwise: the products round differently
    from one policy's own batch (`evaluation.forward: batched`). Returns None where
    `deterministic_rows` does for one of them, or when their layers differ in kind or shape.
    """
    plans = [_mean_plans(policy) for policy in policies]
    if not plans or any(plan is None for plan in plans):
        return None
    found = [plan for plan in plans if plan is not None]
    if len({plan[2] for plan in found}) != 1:
        return None
    squash = found[0][2]
    stacked = _stack_plans([hidden + mean for hidden, mean, _ in found])
    if stacked is None:
        return None
    if squash:
        stacked = (*stacked, ("tanh", None))
    return functools.partial(_run_stacked, stacked)


def stacked_gaussians(
    policies: list[Any],
) -> Callable[[th.Tensor], tuple[th.Tensor, th.Tensor]] | None:
    """`gaussian_rows`' mean and standard deviation for K policies of one architecture in
    one forward pass, as `stacked_actions` computes their actions (K × rows × features in,
    two K × rows × action tensors out; a snapshot of the parameters; up to rounding SB3's
    modules, not bitwise). Returns None where `gaussian_rows` or `stacked_actions` does."""
    if any(gaussian_rows(policy) is None for policy in policies) or not policies:
        return None
    plans = [_mean_plans(policy) for policy in policies]
    found = [plan for plan in plans if plan is not None]
    if len({plan[2] for plan in found}) != 1:
        return None
    hidden = _stack_plans([plan[0] for plan in found])
    mean = _stack_plans([plan[1] for plan in found])
    if hidden is None or mean is None:
        return None
    if found[0][2]:
        heads = [_row_plan(th.nn.Sequential(policy.actor.log_std)) for policy in policies]
        log_std = _stack_plans([head for head in heads if head is not None])
        if log_std is None:
            return None
        return _gaussian(_run_stacked, hidden, mean, log_std, None)
    with th.no_grad():
        scales = th.stack([policy.log_std for policy in policies]).unsqueeze(1)
    return _gaussian(_run_stacked, hidden, mean, None, scales)

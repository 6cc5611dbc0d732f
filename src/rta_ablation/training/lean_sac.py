"""A lean SAC gradient update: SB3's `SAC.train()` arithmetic without its per-step overhead.

`LeanSAC.train` runs the elementwise and matrix operations of stable-baselines3 2.9's
`SAC.train` on the same values in the same order (the actor's squashed-Gaussian sample and
log-probability, the clipped double-Q target, the critic's and the actor's losses, Adam,
the Polyak average) and draws the same random numbers (numpy's for the batch indices,
torch's for the actions), so that after the same steps the parameters, optimizer moments
and replay buffer are bitwise SB3's (tests/training/test_lean_sac.py). On a CPU with small
networks SB3's update is dominated by the cost of issuing many small operations, so what
the lean update leaves out is operations and Python, never arithmetic:

- module calls: each MLP is a loop of `F.linear` and activations over its tensors;
- the replay buffer's per-step sampling: the indices of all gradient steps of one call are
  drawn at once (numpy draws the same numbers as step by step) and gathered with one
  `index_select` per buffer array instead of numpy copies and `th.tensor` conversions;
- the critics' weight gradients in the actor's backward pass, which SB3 computes and then
  discards: the actor's loss reads the critics through detached aliases of their weights;
- per-parameter loops in Adam, `zero_grad` and the Polyak average: each network's
  parameters, gradients and Adam moments are views of one flat buffer (`FlatAdam`), so Adam
  is one call of PyTorch's own single-tensor Adam on the flat buffers, and the Polyak average
  two operations. The parameters stay the same `Parameter` objects in the same optimizers
  and state dicts; saving and loading are unchanged;
- exact no-ops: the multiplication of σ by a tensor of ones, `.float()` of float32 data;
- `set_training_mode`: the eligible networks have no train/eval-dependent layer.

The rollouts get the same treatment (`install_lean_rollout`): the actor's forward pass that
`predict` calls per environment step runs without module calls, and the policy's mode
switch, which SB3 calls twice per step, returns at once when the mode is unchanged.

Models the lean update does not cover (`lean_update_eligible`: gSDE, image or dict
observations, other feature extractors or layers, replay buffer classes other than SB3's own
and `sb3_hooks.EstimatedTransitionReplayBuffer`, memory-optimised buffers, VecNormalize,
optimizers other than plain Adam) train with SB3's `train()` unchanged.
"""

from __future__ import annotations

import types
from collections.abc import Callable, Sequence
from functools import reduce
from typing import Any, NamedTuple, cast

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.sac.policies import LOG_STD_MAX, LOG_STD_MIN, SACPolicy
from torch import nn
from torch.nn import functional as F
from torch.optim.adam import adam as adam_update

from rta_ablation.training.sb3_hooks import (
    _LOG_SQRT_2PI,
    EstimatedTransitionReplayBuffer,
    StartStepsSAC,
)

_Layer = tuple[th.Tensor, th.Tensor, Callable[[th.Tensor], th.Tensor] | None]
"""One `Linear` layer of an MLP: weight, bias and the activation after it (None: none)."""

_ACTIVATIONS: dict[type[nn.Module], Callable[[th.Tensor], th.Tensor]] = {
    nn.ReLU: th.relu,
    nn.Tanh: th.tanh,
}

_ALIGN = 16
"""Elements (of float32: 64 bytes) to which each parameter's place in a flat buffer is
aligned, as torch's CPU allocator aligns a tensor of its own."""


def _modules(net: nn.Module) -> list[nn.Module]:
    return list(net) if isinstance(net, nn.Sequential) else [net]


def _layers(net: nn.Module, detach: bool = False) -> tuple[_Layer, ...]:
    """The layers of a `Linear` or `Linear`/activation `Sequential`; `detach` gives aliases
    without grad.

    The tensors are the parameters themselves (or detached views of them), which the
    optimizers update in place, so the tuple stays current.
    """
    layers: list[_Layer] = []
    for module in _modules(net):
        if isinstance(module, nn.Linear):
            weight: th.Tensor = module.weight
            bias: th.Tensor = module.bias
            if detach:
                weight, bias = weight.detach(), bias.detach()
            layers.append((weight, bias, None))
        else:
            weight, bias, _ = layers[-1]
            layers[-1] = (weight, bias, _ACTIVATIONS[type(module)])
    return tuple(layers)


def _mlp(layers: Sequence[_Layer], x: th.Tensor) -> th.Tensor:
    for weight, bias, activation in layers:
        x = F.linear(x, weight, bias)
        if activation is not None:
            x = activation(x)
    return x


def _plain_mlp(net: nn.Module) -> bool:
    """A `Linear`, or a `Sequential` of biased `Linear`s each followed by at most one
    ReLU/Tanh."""
    modules = _modules(net)
    previous: nn.Module | None = None
    for module in modules:
        if isinstance(module, nn.Linear):
            if module.bias is None:
                return False
        elif type(module) not in _ACTIVATIONS or not isinstance(previous, nn.Linear):
            return False
        previous = module
    return bool(modules) and isinstance(modules[0], nn.Linear)


def _plain_adam(optimizer: th.optim.Optimizer, params: Sequence[th.Tensor]) -> bool:
    """A plain `Adam` over exactly `params`, in one group, whose steps agree."""
    if type(optimizer) is not th.optim.Adam or len(optimizer.param_groups) != 1:
        return False
    group = optimizer.param_groups[0]
    if [id(p) for p in group["params"]] != [id(p) for p in params]:
        return False
    if any(group.get(key) for key in ("amsgrad", "fused", "capturable", "differentiable")):
        return False
    if isinstance(group["lr"], th.Tensor) or group.get("decoupled_weight_decay"):
        return False
    if not all(p.dtype == th.float32 and p.device.type == "cpu" for p in params):
        return False
    steps = {float(optimizer.state[p]["step"]) for p in params if optimizer.state.get(p)}
    started = sum(1 for p in params if optimizer.state.get(p))
    return started in (0, len(params)) and len(steps) <= 1


def lean_update_eligible(model: SAC) -> bool:
    """Whether `LeanSAC.train` covers this model (else it trains with SB3's `train`).

    It covers SB3's MLP `SACPolicy` on a flat `Box` observation without gSDE, with plain
    `Linear`/ReLU/Tanh networks and flatten feature extractors, plain Adam optimizers over
    the actor's and the critics' parameters, trained from SB3's `ReplayBuffer` or
    `EstimatedTransitionReplayBuffer` (which stores more rows but samples as SB3's; not
    memory-optimised) without VecNormalize.
    """
    policy = model.policy
    if type(policy) is not SACPolicy or model.use_sde:
        return False
    actor, critic, target = policy.actor, policy.critic, policy.critic_target
    space = policy.observation_space
    nets: list[Any] = [
        actor.latent_pi,
        actor.mu,
        actor.log_std,
        *critic.q_networks,
        *target.q_networks,
    ]
    return (
        isinstance(space, gym.spaces.Box)
        and not is_image_space(space)
        and all(isinstance(m.features_extractor, FlattenExtractor) for m in (actor, critic, target))
        and all(_plain_mlp(net) for net in nets)
        and _plain_adam(actor.optimizer, list(actor.parameters()))
        and _plain_adam(critic.optimizer, list(critic.parameters()))
        and isinstance(model.replay_buffer, ReplayBuffer)
        and type(model.replay_buffer) in (ReplayBuffer, EstimatedTransitionReplayBuffer)
        and not model.replay_buffer.optimize_memory_usage
        and model._vec_normalize_env is None
        and not model.batch_norm_stats
    )


def _flat_slots(params: Sequence[th.Tensor]) -> tuple[list[int], int]:
    offsets, end = [], 0
    for p in params:
        offsets.append(end)
        end += -(-p.numel() // _ALIGN) * _ALIGN
    return offsets, end


def _flatten(params: Sequence[th.Tensor], offsets: Sequence[int], size: int) -> th.Tensor:
    """Move the parameters' data into one zero-padded buffer; each becomes a view of it."""
    flat = th.zeros(size, dtype=th.float32)
    for p, offset in zip(params, offsets, strict=True):
        view = flat[offset : offset + p.numel()].view_as(p)
        view.copy_(p.detach())
        p.data = view
    return flat


class FlatAdam:
    """One Adam optimizer whose parameters, gradients and moments are views of flat buffers.

    Adam is elementwise: one call of PyTorch's single-tensor Adam on the flat buffers does the
    arithmetic that `optimizer.step()` does tensor by tensor. Each parameter keeps its
    `Parameter` object and its entries in `optimizer.state` (`step`, `exp_avg`,
    `exp_avg_sq`, now views), so state dicts, saving and loading, and SB3's own `train` are
    unchanged. The padding between parameters holds zeros, and Adam keeps it zero.

    Args:
        optimizer: a plain Adam with one parameter group whose parameters' steps agree.
    """

    def __init__(self, optimizer: th.optim.Optimizer) -> None:
        self.optimizer = optimizer
        self.params: tuple[th.Tensor, ...] = tuple(optimizer.param_groups[0]["params"])
        self.offsets, size = _flat_slots(self.params)
        self.param = _flatten(self.params, self.offsets, size)
        self.grad = th.zeros(size, dtype=th.float32)
        self.exp_avg = th.zeros(size, dtype=th.float32)
        self.exp_avg_sq = th.zeros(size, dtype=th.float32)
        self.steps = th.zeros(len(self.params), dtype=th.float32)
        self.step_count = th.zeros((), dtype=th.float32)
        state = optimizer.state
        for i, (p, offset) in enumerate(zip(self.params, self.offsets, strict=True)):
            n = p.numel()
            p.grad = self.grad[offset : offset + n].view_as(p)
            old = state.get(p) or {}
            moments = {}
            for key, flat in (("exp_avg", self.exp_avg), ("exp_avg_sq", self.exp_avg_sq)):
                moments[key] = flat[offset : offset + n].view_as(p)
                if key in old:
                    moments[key].copy_(old[key])
            if "step" in old:
                self.step_count.copy_(old["step"])
            state[p] = {"step": self.steps[i], **moments}
        self.steps.fill_(self.step_count)
        self._state = state
        self._grads = tuple(p.grad for p in self.params)

    def current(self) -> bool:
        """Whether the optimizer and the gradients still use these buffers (loading an
        optimizer state or dropping the gradients replaces them; parameters are only ever
        updated in place)."""
        return self.optimizer.state is self._state and all(
            p.grad is g for p, g in zip(self.params, self._grads, strict=True)
        )

    def zero_grad(self) -> None:
        """Zero the gradients; backward passes then accumulate into them (0 + g = g)."""
        self.grad.zero_()

    def step(self) -> None:
        """One Adam step of every parameter: `optimizer.step()`'s arithmetic."""
        adam_step(
            self.optimizer, self.param, self.grad, self.exp_avg, self.exp_avg_sq, self.step_count
        )
        self.steps.fill_(self.step_count)


def adam_step(
    optimizer: th.optim.Optimizer,
    param: th.Tensor,
    grad: th.Tensor,
    exp_avg: th.Tensor,
    exp_avg_sq: th.Tensor,
    step_count: th.Tensor,
) -> None:
    """PyTorch's single-tensor Adam on flat buffers with the settings of the optimizer's
    one group (elementwise: one call does what `optimizer.step()` does per tensor)."""
    group = optimizer.param_groups[0]
    beta1, beta2 = group["betas"]
    adam_update(
        [param],
        [grad],
        [exp_avg],
        [exp_avg_sq],
        [],
        [step_count],
        foreach=False,
        amsgrad=False,
        beta1=beta1,
        beta2=beta2,
        lr=group["lr"],
        weight_decay=group["weight_decay"],
        eps=group["eps"],
        maximize=group["maximize"],
    )


class _Networks(NamedTuple):
    """What the lean update reads and writes, gathered for one policy object."""

    policy_id: int
    latent_pi: tuple[_Layer, ...]
    mu: tuple[_Layer, ...]
    log_std: tuple[_Layer, ...]
    critics: tuple[tuple[_Layer, ...], ...]
    frozen_critics: tuple[tuple[_Layer, ...], ...]
    targets: tuple[tuple[_Layer, ...], ...]
    actor_adam: FlatAdam
    critic_adam: FlatAdam
    target_params: tuple[th.Tensor, ...]
    target_flat: th.Tensor

    def current(self, policy: SACPolicy) -> bool:
        return (
            self.policy_id == id(policy)
            and self.actor_adam.current()
            and self.critic_adam.current()
        )


def _networks(policy: SACPolicy) -> _Networks:
    actor, critic, target = policy.actor, policy.critic, policy.critic_target
    # The flat buffers first: detached aliases must be taken of the parameters' final data.
    actor_adam = FlatAdam(actor.optimizer)
    critic_adam = FlatAdam(critic.optimizer)
    # SB3's polyak_update zips critic.parameters() with critic_target.parameters(): the
    # target's buffer has the critics' layout, and the average runs on the two buffers.
    target_params = tuple(target.parameters())
    target_flat = _flatten(target_params, critic_adam.offsets, critic_adam.param.numel())
    return _Networks(
        policy_id=id(policy),
        latent_pi=_layers(actor.latent_pi),
        mu=_layers(actor.mu),
        log_std=_layers(cast(nn.Module, actor.log_std)),
        critics=tuple(_layers(q) for q in critic.q_networks),
        frozen_critics=tuple(_layers(q, detach=True) for q in critic.q_networks),
        targets=tuple(_layers(q, detach=True) for q in target.q_networks),
        actor_adam=actor_adam,
        critic_adam=critic_adam,
        target_params=target_params,
        target_flat=target_flat,
    )


def install_lean_rollout(policy: SACPolicy) -> None:
    """Give an eligible policy a lean actor forward pass and mode switch for rollouts.

    The actor's `forward` (which `predict` calls once per environment step) runs the same
    operations as SB3's (the squashed-Gaussian sample from one `normal_()` draw, or tanh of
    the mean when deterministic), so actions and the random stream are bitwise SB3's.
    `set_training_mode`, which SB3 calls twice per environment step and which visits every
    module, returns at once when the policy is in that mode already: the eligible networks
    compute the same in either mode. Both are methods bound to the actor and the policy
    (their layers kept on the actor), so a deep copy of the policy runs its own parameters.
    """
    actor = policy.actor
    actor._lean_layers = (  # type: ignore[assignment]
        _layers(actor.latent_pi),
        _layers(actor.mu),
        _layers(cast(nn.Module, actor.log_std)),
    )
    actor.forward = types.MethodType(_lean_actor_forward, actor)  # type: ignore[method-assign]
    policy.set_training_mode = types.MethodType(  # type: ignore[method-assign]
        _lean_set_training_mode, policy
    )


def _lean_actor_forward(actor: Any, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
    """`install_lean_rollout`'s actor `forward`."""
    latent_pi, mu, log_std_net = actor._lean_layers
    latent = _mlp(latent_pi, obs.float().flatten(1))
    mean = _mlp(mu, latent)
    if deterministic:
        return th.tanh(mean)
    log_std = th.clamp(_mlp(log_std_net, latent), LOG_STD_MIN, LOG_STD_MAX)
    eps = th.empty(mean.shape, dtype=mean.dtype, device=mean.device).normal_()
    return th.tanh(mean + eps * log_std.exp())


def _lean_set_training_mode(policy: Any, mode: bool) -> None:
    """`install_lean_rollout`'s `set_training_mode`: SB3's, only when the mode changes."""
    if policy.training != mode:
        type(policy).set_training_mode(policy, mode)


class Batches(NamedTuple):
    """Replay samples of all gradient steps of one call, each of shape (steps, batch, ...).

    Attributes:
        observations: float32 observations, flattened per sample.
        actions: stored actions (in the policy's [-1, 1] space).
        next_observations: float32 next observations, flattened per sample.
        discounts: γ·(1 − done), done not counting time-limit truncations; shape (…, 1).
        rewards: stored rewards; shape (…, 1).
    """

    observations: th.Tensor
    actions: th.Tensor
    next_observations: th.Tensor
    discounts: th.Tensor
    rewards: th.Tensor


def sample_batches(buffer: ReplayBuffer, steps: int, batch_size: int, gamma: float) -> Batches:
    """`steps` replay batches: the ones `steps` calls of `buffer.sample` would return.

    The indices come from numpy's global generator as in `ReplayBuffer.sample`: per batch
    the rows, then the env of each row. With one env the env draws consume no random numbers
    (`randint(0, 1)`), so the rows of all batches are drawn in one call.
    """
    upper = buffer.buffer_size if buffer.full else buffer.pos
    n_envs = buffer.n_envs
    # SB3 samples with numpy's legacy global generator: the draws must be the same.
    if n_envs == 1:
        flat = np.random.randint(0, upper, size=steps * batch_size)  # noqa: NPY002
    else:
        parts = []
        for _ in range(steps):
            rows = np.random.randint(0, upper, size=batch_size)  # noqa: NPY002
            envs = np.random.randint(0, high=n_envs, size=(batch_size,))  # noqa: NPY002
            parts.append(rows * n_envs + envs)
        flat = np.concatenate(parts)
    index = th.from_numpy(flat)

    def gather(array: np.ndarray) -> th.Tensor:
        rows = th.from_numpy(array).reshape(buffer.buffer_size * n_envs, -1)
        return rows.index_select(0, index).reshape(steps, batch_size, -1)

    dones = gather(buffer.dones) * (1 - gather(buffer.timeouts))
    return Batches(
        observations=gather(buffer.observations).float(),
        actions=gather(buffer.actions),
        next_observations=gather(buffer.next_observations).float(),
        # SB3's target is r + (1 − done)·γ·Q', evaluated left to right.
        discounts=(1 - dones) * gamma,
        rewards=gather(buffer.rewards),
    )


class LeanSAC(SAC):
    """SB3's SAC whose gradient update is `lean_sac`'s: the same results, less overhead.

    Models the lean update does not cover (`lean_update_eligible`) use SB3's `train`.
    """

    _lean_networks: _Networks | None = None
    _lean_eligible: bool = False

    def _setup_model(self) -> None:
        super()._setup_model()
        self._lean_networks = None
        self._lean_eligible = lean_update_eligible(self)
        if self._lean_eligible:
            install_lean_rollout(self.policy)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_lean_networks", "_lean_eligible"]

    def _lean_prepare(self) -> _Networks | None:
        nets = self._lean_networks
        if nets is not None and nets.current(self.policy):
            return nets
        # Rebuilding keeps every value; it needs the optimizers to be eligible still (after
        # a loaded optimizer state, for instance).
        self._lean_eligible = lean_update_eligible(self)
        self._lean_networks = _networks(self.policy) if self._lean_eligible else None
        return self._lean_networks

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        nets = self._lean_prepare() if self._lean_eligible else None
        if nets is None:
            super().train(gradient_steps, batch_size)
            return
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        if self.ent_coef_optimizer is not None:
            optimizers.append(self.ent_coef_optimizer)
        self._update_learning_rate(optimizers)

        assert isinstance(self.replay_buffer, ReplayBuffer)
        batches = sample_batches(self.replay_buffer, gradient_steps, batch_size, self.gamma)
        epsilon = self.actor.action_dist.epsilon
        actor_losses, critic_losses, ent_coef_losses = [], [], []
        ent_coefs: list[float] = []

        for step in range(gradient_steps):
            obs = batches.observations[step]
            next_obs = batches.next_observations[step]
            actions_pi, log_prob = _action_log_prob(nets, obs, epsilon)

            if self.ent_coef_optimizer is not None:
                assert self.log_ent_coef is not None and isinstance(self.target_entropy, float)
                ent_coef = th.exp(self.log_ent_coef.detach())
                ent_coef_loss = -(
                    self.log_ent_coef * (log_prob + self.target_entropy).detach()
                ).mean()
                ent_coef_losses.append(ent_coef_loss.detach())
                self.ent_coef_optimizer.zero_grad()
                ent_coef_loss.backward()
                self.ent_coef_optimizer.step()
                ent_coefs.append(ent_coef.item())
            else:
                ent_coef = self.ent_coef_tensor

            with th.no_grad():
                next_actions, next_log_prob = _action_log_prob(nets, next_obs, epsilon)
                next_input = th.cat([next_obs, next_actions], dim=1)
                # The minimum's value (no gradient is taken here) without stacking.
                next_q = reduce(th.minimum, [_mlp(q, next_input) for q in nets.targets])
                next_q = next_q - ent_coef * next_log_prob
                target_q = batches.rewards[step] + batches.discounts[step] * next_q

            critic_input = th.cat([obs, batches.actions[step]], dim=1)
            # SB3's sum() starts from 0; 0 + loss is that loss exactly.
            critic_loss = 0.5 * reduce(
                th.add, [F.mse_loss(_mlp(q, critic_input), target_q) for q in nets.critics]
            )
            critic_losses.append(critic_loss.detach())
            nets.critic_adam.zero_grad()
            critic_loss.backward()
            nets.critic_adam.step()

            pi_input = th.cat([obs, actions_pi], dim=1)
            q_pi = th.cat([_mlp(q, pi_input) for q in nets.frozen_critics], dim=1)
            min_q_pi, _ = th.min(q_pi, dim=1, keepdim=True)
            actor_loss = (ent_coef * log_prob - min_q_pi).mean()
            actor_losses.append(actor_loss.detach())
            nets.actor_adam.zero_grad()
            actor_loss.backward()
            nets.actor_adam.step()

            if step % self.target_update_interval == 0:
                target, source = nets.target_flat, nets.critic_adam.param
                with th.no_grad():
                    target.mul_(1 - self.tau)
                    th.add(target, source, alpha=self.tau, out=target)

        if self.ent_coef_optimizer is None:
            ent_coefs = [self.ent_coef_tensor.item()] * gradient_steps
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/ent_coef", np.mean(ent_coefs))
        self.logger.record("train/actor_loss", _mean(actor_losses))
        self.logger.record("train/critic_loss", _mean(critic_losses))
        if ent_coef_losses:
            self.logger.record("train/ent_coef_loss", _mean(ent_coef_losses))


class LeanStartStepsSAC(StartStepsSAC, LeanSAC):
    """`StartStepsSAC` with `LeanSAC`'s gradient update."""


def _action_log_prob(
    nets: _Networks, obs: th.Tensor, epsilon: float
) -> tuple[th.Tensor, th.Tensor]:
    """SB3's `Actor.action_log_prob`: a reparametrised tanh-Gaussian sample and its log π
    (as a column)."""
    latent = _mlp(nets.latent_pi, obs)
    mean = _mlp(nets.mu, latent)
    log_std = _mlp(nets.log_std, latent)
    # Normal.rsample: one normal_() draw of the batch's shape, then loc + eps · scale.
    eps = th.empty(mean.shape, dtype=mean.dtype, device=mean.device).normal_()
    return squashed_sample(mean, log_std, eps, epsilon)


def squashed_sample(
    mean: th.Tensor, log_std: th.Tensor, eps: th.Tensor, epsilon: float
) -> tuple[th.Tensor, th.Tensor]:
    """SB3's squashed-Gaussian sample from the noise `eps` and its log π, summed over the
    last dimension (kept, as a column: the values and gradients of SB3's sums then
    `reshape(-1, 1)`)."""
    log_std = th.clamp(log_std, LOG_STD_MIN, LOG_STD_MAX)
    # SB3 multiplies exp(log σ) by a tensor of ones first: exact, so left out.
    std = log_std.exp()
    gaussian = mean + eps * std
    actions = th.tanh(gaussian)
    log_prob = -((gaussian - mean) ** 2) / (2 * std**2) - std.log() - _LOG_SQRT_2PI
    log_prob = log_prob.sum(dim=-1, keepdim=True) - th.sum(
        th.log(1 - actions**2 + epsilon), dim=-1, keepdim=True
    )
    return actions, log_prob


def _mean(values: list[th.Tensor]) -> Any:
    """SB3's logged mean: numpy's mean of the values' `.item()`s."""
    return np.mean([v.item() for v in values])

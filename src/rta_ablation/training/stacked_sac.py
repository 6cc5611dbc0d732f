"""The gradient updates of K lean SAC models run as one: stacked parameters, batched products.

`SeedStack.train` does, for K models of one architecture (typically the seeds of one
grid cell trained together in one process, `training.group`), what K calls of
`LeanSAC.train` do, with each layer of all K agents one batched matrix product
(`torch.baddbmm`) and one Adam step and one Polyak average for all of them. It pays on one
CPU core because a small network's update is mostly per-operation overhead
(docs/training.md, "Seeds trained together").

What each agent keeps as its own:

- its parameters, Adam moments and target critics: they live in its model as always
  (`lean_sac.FlatAdam`'s flat buffers) and are copied into the stack for one call and back
  after it, so saving, loading, checkpoints and rollouts see an ordinary model;
- its replay samples and noise: drawn by `lean_sac.sample_batches` and the same `normal_()`
  calls as its own lean update, from its own random streams (the caller swaps them in,
  `draws`), so an agent draws exactly the numbers it would draw alone;
- its losses: the stacked loss is the sum of the agents' losses, so each agent's
  parameters get exactly the gradient of its own loss.

The arithmetic is the lean update's, operation for operation, except the matrix products:
a batched product rounds differently from one `F.linear`, so an agent's parameters differ
from its lean update's by about 1e-7 relative per update, and two trainings of the same
seed part after some hundreds of updates, as two runs of one update on different BLAS
kernels would. An agent's result does not depend on the other agents of its stack (the
batched product computes each agent's matrices on their own); tests/training check both.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager
from typing import Any, NamedTuple

import numpy as np
import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from torch.nn import functional as F

from rta_ablation.training.lean_sac import (
    FlatAdam,
    LeanSAC,
    _Layer,
    _Networks,
    adam_step,
    sample_batches,
    squashed_sample,
)

_Stacked = tuple[th.Tensor, th.Tensor, Callable[[th.Tensor], th.Tensor] | None]
"""One stacked layer: weight (G, out, in), bias (G, 1, out), activation (None: none)."""

Draws = Callable[[int], AbstractContextManager[Any]]
"""`draws(k)`: a context in which agent k's random streams are the global ones."""


class _Slot(NamedTuple):
    """Where a layer's weight and bias sit in a flat buffer, and the activation after it."""

    weight: tuple[int, tuple[int, ...]]
    bias: tuple[int, tuple[int, ...]]
    activation: Callable[[th.Tensor], th.Tensor] | None


def _slots(layers: Sequence[_Layer], adam: FlatAdam) -> tuple[_Slot, ...]:
    offsets = {id(p): o for p, o in zip(adam.params, adam.offsets, strict=True)}
    return tuple(
        _Slot((offsets[id(w)], tuple(w.shape)), (offsets[id(b)], tuple(b.shape)), act)
        for w, b, act in layers
    )


def why_not_stackable(models: Sequence[Any]) -> str:
    """Why `SeedStack` cannot update these models together ("" when it can)."""
    if not models:
        return "no models"
    first = models[0]
    for model in models:
        if not isinstance(model, LeanSAC) or not model._lean_eligible:
            return f"{type(model).__name__} does not use the lean SAC update"
        if (model.ent_coef_optimizer is None) != (first.ent_coef_optimizer is None):
            return "some agents learn their entropy coefficient and some do not"
        if model.ent_coef_optimizer is not None and not _plain_alpha(model):
            return "an entropy coefficient's optimizer is not a plain Adam"
        if model.target_update_interval != 1:
            return "target_update_interval is not 1"
        buffer = model.replay_buffer
        if not isinstance(buffer, ReplayBuffer) or buffer.n_envs != 1:
            return "the replay buffer is not one env's"
        if model.tau != first.tau or model.batch_size != first.batch_size:
            return "the agents' tau or batch size differ"
    nets = [m._lean_prepare() for m in models]
    if any(n is None for n in nets):
        return "a model is no longer eligible for the lean update"
    layouts = {_layout_key(n) for n in nets if n is not None}
    if len(layouts) != 1:
        return "the agents' networks differ in shape or activation"
    hypers = {_adam_key(n.actor_adam) + _adam_key(n.critic_adam) for n in nets if n is not None}
    if len(hypers) != 1:
        return "the agents' Adam settings differ"
    steps = {
        (float(n.actor_adam.step_count), float(n.critic_adam.step_count))
        for n in nets
        if n is not None
    }
    if len(steps) != 1:
        return "the agents' Adam step counts differ"
    return ""


def _plain_alpha(model: LeanSAC) -> bool:
    optimizer = model.ent_coef_optimizer
    if type(optimizer) is not th.optim.Adam or len(optimizer.param_groups) != 1:
        return False
    group = optimizer.param_groups[0]
    return not any(group.get(key) for key in ("amsgrad", "fused", "capturable", "differentiable"))


def _layout_key(nets: _Networks) -> tuple[Any, ...]:
    def shapes(layers: Sequence[_Layer]) -> tuple[Any, ...]:
        return tuple((tuple(w.shape), tuple(b.shape), act) for w, b, act in layers)

    return (
        shapes(nets.latent_pi),
        shapes(nets.mu),
        shapes(nets.log_std),
        tuple(shapes(q) for q in nets.critics),
        nets.actor_adam.param.numel(),
        nets.critic_adam.param.numel(),
        tuple(nets.actor_adam.offsets),
        tuple(nets.critic_adam.offsets),
    )


def _adam_key(adam: FlatAdam) -> tuple[Any, ...]:
    group = adam.optimizer.param_groups[0]
    return (
        tuple(group["betas"]),
        group["lr"],
        group["eps"],
        group["weight_decay"],
        group["maximize"],
    )


class _Buffers:
    """One role's stacked flat buffers: rows are the agents' flat buffers (their layout)."""

    def __init__(self, k: int, size: int, moments: bool) -> None:
        self.data = th.zeros((k, size))
        self.grad = th.zeros((k, size)) if moments else None
        self.exp_avg = th.zeros((k, size)) if moments else None
        self.exp_avg_sq = th.zeros((k, size)) if moments else None


def _view(flat: th.Tensor, groups: int, row: int, offset: int, shape: tuple[int, ...]) -> th.Tensor:
    """Groups' tensors of one slot: from `flat` seen as (groups, row), columns
    offset..offset+numel, shaped (groups, *shape)."""
    numel = int(np.prod(shape, dtype=np.int64))
    return flat.view(groups, row)[:, offset : offset + numel].view(groups, *shape)


class SeedStack:
    """K lean SAC models' gradient updates as one (see the module's docs).

    Args:
        models: the agents' models; `why_not_stackable(models)` must be "".
        batched: each layer one batched product for all agents; False computes each
            agent's (and critic's) product with its own `F.linear`, the lean update's
            products: then every agent is bitwise its lean update (a check of the rest of
            the arithmetic, slower than K lean updates).

    Raises:
        ValueError: the models cannot be stacked (the reason).
    """

    def __init__(self, models: Sequence[LeanSAC], batched: bool = True) -> None:
        self.mlp = _mlp if batched else _mlp_per_group
        reason = why_not_stackable(models)
        if reason:
            raise ValueError(f"cannot stack these SAC models: {reason}")
        self.models = tuple(models)
        self.k = k = len(models)
        nets = self._nets()
        first = nets[0]
        self.n_critics = n_critics = len(first.critics)
        actor_size = first.actor_adam.param.numel()
        critic_size = first.critic_adam.param.numel()
        if critic_size % n_critics:
            raise ValueError("cannot stack these SAC models: the critics' layouts differ")
        row = critic_size // n_critics
        self.actor = _Buffers(k, actor_size, moments=True)
        self.critic = _Buffers(k, critic_size, moments=True)
        self.target = _Buffers(k, critic_size, moments=False)
        self.actor_step = th.zeros(())
        self.critic_step = th.zeros(())

        def actor_layers(slots: Sequence[_Slot]) -> tuple[_Stacked, ...]:
            return tuple(self._layer(self.actor, k, actor_size, s) for s in slots)

        self.latent_pi = actor_layers(_slots(first.latent_pi, first.actor_adam))
        self.mu = actor_layers(_slots(first.mu, first.actor_adam))
        self.log_std = actor_layers(_slots(first.log_std, first.actor_adam))
        # Critic q of agent i is group i·n_critics + q of the critic buffer seen as rows of
        # one critic each; each critic's slots, relative to its own row, must agree.
        # (The target buffer has the critics' layout: the same slots serve both.)
        per_critic = [_slots(first.critics[q], first.critic_adam) for q in range(n_critics)]
        base = per_critic[0]
        for q, slots in enumerate(per_critic):
            for a, b in zip(slots, base, strict=True):
                if a.weight[0] - q * row != b.weight[0] or a.bias[0] - q * row != b.bias[0]:
                    raise ValueError("cannot stack these SAC models: the critics' layouts differ")
        groups = k * n_critics
        self.critics = tuple(self._layer(self.critic, groups, row, s) for s in base)
        self.frozen_critics = tuple((w.detach(), b.detach(), act) for w, b, act in self.critics)
        self.targets = tuple(
            (
                _view(self.target.data, groups, row, *s.weight).transpose(1, 2),
                _view(self.target.data, groups, row, s.bias[0], (1, *s.bias[1])),
                s.activation,
            )
            for s in base
        )
        self.alpha = _Alpha(models) if models[0].ent_coef_optimizer is not None else None
        self.epsilon = models[0].actor.action_dist.epsilon
        self.tau = models[0].tau
        self.action_dim = int(first.mu[-1][0].shape[0])

    @staticmethod
    def _layer(buffers: _Buffers, groups: int, row: int, slot: _Slot) -> _Stacked:
        """A stacked layer whose weight and bias are leaves aliasing `buffers.data`, with
        gradients aliasing `buffers.grad` (backward passes accumulate into them in place).
        The weight is stored transposed, as `baddbmm` takes it."""
        assert buffers.grad is not None
        tensors = []
        for offset, shape in (slot.weight, (slot.bias[0], (1, *slot.bias[1]))):
            value = _view(buffers.data, groups, row, offset, shape)
            grad = _view(buffers.grad, groups, row, offset, shape)
            param = th.nn.Parameter(value)  # shares the buffer's storage
            param.grad = grad
            tensors.append(param)
        weight, bias = tensors
        return weight.transpose(1, 2), bias, slot.activation

    def _nets(self) -> list[_Networks]:
        nets = [m._lean_prepare() for m in self.models]
        if any(n is None for n in nets):
            raise ValueError("a stacked model is no longer eligible for the lean update")
        return [n for n in nets if n is not None]

    def _load(self, nets: Sequence[_Networks]) -> None:
        """Copy the agents' parameters, moments and targets into the stack."""
        for i, n in enumerate(nets):
            for buffers, adam in ((self.actor, n.actor_adam), (self.critic, n.critic_adam)):
                buffers.data[i].copy_(adam.param)
                assert buffers.exp_avg is not None and buffers.exp_avg_sq is not None
                buffers.exp_avg[i].copy_(adam.exp_avg)
                buffers.exp_avg_sq[i].copy_(adam.exp_avg_sq)
            self.target.data[i].copy_(n.target_flat)
        self.actor_step.copy_(nets[0].actor_adam.step_count)
        self.critic_step.copy_(nets[0].critic_adam.step_count)

    def _store(self, nets: Sequence[_Networks]) -> None:
        """Copy the stack back into the agents' models."""
        for i, n in enumerate(nets):
            for buffers, adam, step in (
                (self.actor, n.actor_adam, self.actor_step),
                (self.critic, n.critic_adam, self.critic_step),
            ):
                assert buffers.exp_avg is not None and buffers.exp_avg_sq is not None
                adam.param.copy_(buffers.data[i])
                adam.exp_avg.copy_(buffers.exp_avg[i])
                adam.exp_avg_sq.copy_(buffers.exp_avg_sq[i])
                adam.step_count.copy_(step)
                adam.steps.fill_(adam.step_count)
            n.target_flat.copy_(self.target.data[i])

    def _adam(self, buffers: _Buffers, adam: FlatAdam, step: th.Tensor) -> None:
        assert buffers.grad is not None and buffers.exp_avg is not None
        assert buffers.exp_avg_sq is not None
        adam_step(
            adam.optimizer,
            buffers.data.view(-1),
            buffers.grad.view(-1),
            buffers.exp_avg.view(-1),
            buffers.exp_avg_sq.view(-1),
            step,
        )

    def _action_log_prob(self, obs: th.Tensor, eps: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """`lean_sac._action_log_prob` of every agent: obs (K, batch, n), eps (K, batch, a)."""
        latent = self.mlp(self.latent_pi, obs)
        return squashed_sample(
            self.mlp(self.mu, latent), self.mlp(self.log_std, latent), eps, self.epsilon
        )

    def _q(self, layers: Sequence[_Stacked], x: th.Tensor) -> th.Tensor:
        """Every agent's critics: x (K, batch, n) -> (K, n_critics, batch, 1)."""
        k, batch, n = x.shape
        x = x.unsqueeze(1).expand(k, self.n_critics, batch, n).reshape(-1, batch, n)
        return self.mlp(layers, x).view(k, self.n_critics, batch, 1)

    def train(self, gradient_steps: int, batch_size: int, draws: Draws) -> None:
        """`gradient_steps` updates of every agent: what `model.train(gradient_steps,
        batch_size)` does for each model, with agent k's samples and noise drawn inside
        `draws(k)`."""
        nets = self._nets()
        k, models = self.k, self.models
        samples, noises = [], []
        for i, model in enumerate(models):
            optimizers = [model.actor.optimizer, model.critic.optimizer]
            if model.ent_coef_optimizer is not None:
                optimizers.append(model.ent_coef_optimizer)
            model._update_learning_rate(optimizers)
            assert isinstance(model.replay_buffer, ReplayBuffer)
            with draws(i):
                samples.append(
                    sample_batches(model.replay_buffer, gradient_steps, batch_size, model.gamma)
                )
                # The lean update's draws, step by step: the policy's, then the next actions'.
                eps = th.empty((gradient_steps, 2, batch_size, self.action_dim))
                for step in range(gradient_steps):
                    eps[step, 0].normal_()
                    eps[step, 1].normal_()
                noises.append(eps)
        lrs = {_adam_key(n.actor_adam) + _adam_key(n.critic_adam) for n in nets}
        if len(lrs) != 1:
            raise ValueError("the stacked agents' learning rates differ")
        batches = [th.stack([getattr(s, name) for s in samples], dim=1) for name in _BATCH_FIELDS]
        noise = th.stack(noises, dim=2)  # (steps, 2, K, batch, action dim)
        if self.alpha is None:
            ent_coef = th.stack([m.ent_coef_tensor.reshape(()) for m in models]).view(k, 1, 1)
        else:  # each step's, from `_Alpha.step`
            ent_coef = th.ones(k, 1, 1)
        self._load(nets)
        if self.alpha is not None:
            self.alpha.load()
        with warnings.catch_warnings():
            # The 1-wide output layers' stacked biases are strided views of the flat
            # gradient buffer; autograd accumulates into them in place all the same.
            warnings.filterwarnings("ignore", message="grad and param do not obey")
            self._steps(nets, gradient_steps, batches, noise, ent_coef)

    def _steps(
        self,
        nets: Sequence[_Networks],
        gradient_steps: int,
        batches: Sequence[th.Tensor],
        noise: th.Tensor,
        ent_coef: th.Tensor,
    ) -> None:
        observations, actions, next_observations, discounts, rewards = batches
        models = self.models
        first = nets[0]
        critic_losses, actor_losses = [], []
        alpha = self.alpha
        tau = self.tau

        for step in range(gradient_steps):
            obs, next_obs = observations[step], next_observations[step]
            actions_pi, log_prob = self._action_log_prob(obs, noise[step, 0])
            if alpha is not None:  # the coefficient before its step, as SB3's
                ent_coef = alpha.step(log_prob)

            with th.no_grad():
                next_actions, next_log_prob = self._action_log_prob(next_obs, noise[step, 1])
                next_q = self._q(self.targets, th.cat([next_obs, next_actions], dim=2))
                next_q = th.min(next_q, dim=1).values - ent_coef * next_log_prob
                target_q = rewards[step] + discounts[step] * next_q

            q = self._q(self.critics, th.cat([obs, actions[step]], dim=2))
            mse = F.mse_loss(q, target_q.unsqueeze(1).expand_as(q), reduction="none")
            per_critic = mse.mean(dim=(2, 3))  # (K, n_critics)
            per_agent = per_critic[:, 0]
            for c in range(1, self.n_critics):
                per_agent = per_agent + per_critic[:, c]
            critic_loss = 0.5 * per_agent
            critic_losses.append(critic_loss.detach())
            assert self.critic.grad is not None and self.actor.grad is not None
            self.critic.grad.zero_()
            critic_loss.sum().backward()
            self._adam(self.critic, first.critic_adam, self.critic_step)

            q_pi = self._q(self.frozen_critics, th.cat([obs, actions_pi], dim=2))
            min_q_pi = th.min(q_pi, dim=1).values
            actor_loss = (ent_coef * log_prob - min_q_pi).mean(dim=(1, 2))
            actor_losses.append(actor_loss.detach())
            self.actor.grad.zero_()
            actor_loss.sum().backward()
            self._adam(self.actor, first.actor_adam, self.actor_step)

            with th.no_grad():
                self.target.data.mul_(1 - tau)
                th.add(self.target.data, self.critic.data, alpha=tau, out=self.target.data)

        self._store(nets)
        critic_mean = th.stack(critic_losses).double().mean(dim=0)
        actor_mean = th.stack(actor_losses).double().mean(dim=0)
        if alpha is not None:
            alpha.store()
            coefs, alpha_losses = alpha.logged()
        for i, model in enumerate(models):
            model._n_updates += gradient_steps
            model.logger.record("train/n_updates", model._n_updates, exclude="tensorboard")
            if alpha is None:
                model.logger.record("train/ent_coef", float(model.ent_coef_tensor))
            else:
                model.logger.record("train/ent_coef", float(coefs[i]))
                model.logger.record("train/ent_coef_loss", float(alpha_losses[i]))
            model.logger.record("train/actor_loss", float(actor_mean[i]))
            model.logger.record("train/critic_loss", float(critic_mean[i]))


class _Alpha:
    """The agents' learned entropy coefficients (log α, SB3's `ent_coef="auto"`) stacked,
    with their Adam moments: copied in from the models for one call and back after it."""

    def __init__(self, models: Sequence[LeanSAC]) -> None:
        self.models = tuple(models)
        k = len(models)
        self.log_alpha = th.zeros(k, requires_grad=True)
        self.exp_avg = th.zeros(k)
        self.exp_avg_sq = th.zeros(k)
        self.step_count = th.zeros(())
        self.target = th.tensor([float(m.target_entropy) for m in models]).view(k, 1, 1)
        self.coefs: list[th.Tensor] = []
        self.losses: list[th.Tensor] = []

    def _state(self, model: LeanSAC) -> dict[str, Any]:
        assert model.ent_coef_optimizer is not None and model.log_ent_coef is not None
        return model.ent_coef_optimizer.state.setdefault(model.log_ent_coef, {})

    def load(self) -> None:
        steps = set()
        with th.no_grad():
            for i, model in enumerate(self.models):
                assert model.log_ent_coef is not None
                self.log_alpha[i] = model.log_ent_coef.detach().reshape(())
                state = self._state(model)
                steps.add(float(state["step"]) if "step" in state else 0.0)
                for name in ("exp_avg", "exp_avg_sq"):
                    value = state.get(name)
                    getattr(self, name)[i] = 0.0 if value is None else value.reshape(())
        if len(steps) != 1:
            raise ValueError("the stacked agents' entropy-coefficient Adam steps differ")
        self.step_count.fill_(steps.pop())
        self.coefs, self.losses = [], []

    def step(self, log_prob: th.Tensor) -> th.Tensor:
        """One step of every agent's coefficient (SB3's loss and Adam); the coefficients
        before it, shaped (K, 1, 1)."""
        k = self.log_alpha.shape[0]
        coef = th.exp(self.log_alpha.detach()).view(k, 1, 1)
        loss = -(self.log_alpha.view(k, 1, 1) * (log_prob + self.target).detach()).mean(dim=(1, 2))
        self.coefs.append(coef.view(k))
        self.losses.append(loss.detach())
        self.log_alpha.grad = None
        loss.sum().backward()
        assert self.log_alpha.grad is not None
        optimizer = self.models[0].ent_coef_optimizer
        assert optimizer is not None
        with th.no_grad():
            adam_step(
                optimizer,
                self.log_alpha,
                self.log_alpha.grad,
                self.exp_avg,
                self.exp_avg_sq,
                self.step_count,
            )
        return coef

    def store(self) -> None:
        with th.no_grad():
            for i, model in enumerate(self.models):
                assert model.log_ent_coef is not None
                model.log_ent_coef.copy_(self.log_alpha[i].reshape(model.log_ent_coef.shape))
                state = self._state(model)
                shape = model.log_ent_coef.shape
                state["step"] = self.step_count.clone()
                state["exp_avg"] = self.exp_avg[i].reshape(shape).clone()
                state["exp_avg_sq"] = self.exp_avg_sq[i].reshape(shape).clone()

    def logged(self) -> tuple[np.ndarray, np.ndarray]:
        """Per agent, the mean coefficient and loss of the call (SB3's logged means)."""
        coefs = np.mean([c.numpy() for c in self.coefs], axis=0)
        losses = np.mean([loss.numpy() for loss in self.losses], axis=0)
        return coefs, losses


_BATCH_FIELDS = ("observations", "actions", "next_observations", "discounts", "rewards")


_IN_PLACE: dict[Callable[[th.Tensor], th.Tensor], Callable[[th.Tensor], th.Tensor]] = {
    th.relu: th.relu_,
    th.tanh: th.tanh_,
}
"""The activations' in-place forms: the same values, and autograd's backward of the in-place
form is the out-of-place one's (both save the result); writing into the product's fresh
output spares allocating and first touching an activation-sized tensor per layer."""


def _mlp(layers: Sequence[_Stacked], x: th.Tensor) -> th.Tensor:
    """A stacked MLP: x (G, batch, in) -> (G, batch, out), one `baddbmm` per layer, each
    activation in place on the product (`baddbmm`'s backward does not use its output)."""
    for weight_t, bias, activation in layers:
        x = th.baddbmm(bias, x, weight_t)
        if activation is not None:
            x = _IN_PLACE.get(activation, activation)(x)
    return x


def _mlp_per_group(layers: Sequence[_Stacked], x: th.Tensor) -> th.Tensor:
    """`_mlp` with each group's product its own `F.linear` (the lean update's)."""
    for weight_t, bias, activation in layers:
        x = th.stack(
            [F.linear(x[g], weight_t[g].t(), bias[g, 0]) for g in range(weight_t.shape[0])]
        )
        if activation is not None:
            x = activation(x)
    return x

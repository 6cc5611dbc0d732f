"""Prototype benchmark: do K SAC agents ("seeds") trained together in one process pay on one core?

Measures, with `torch.set_num_threads(1)`, the cost per agent-update of two ways to run the
gradient updates of K SAC agents of the project's spinup preset (`sac_<env>_spinup.yaml`:
actor and twin critics of [64, 64] ReLU layers, batch 256, Adam lr 0.001, τ 0.005, γ 0.99,
fixed α 0.2, calls of 50 gradient steps):

- single: K models built by the project (`algorithms.build_model`, so `lean_sac.LeanSAC`'s
  update, bitwise SB3's), each trained by its own `train(gradient_steps=50, batch_size=256)`,
  round robin;
- stacked (`StackedSAC`, this file): the K agents' parameters stacked (weights of shape
  (K, out, in); the twin critics as 2K), every layer one `torch.baddbmm` for all agents,
  one Adam step (PyTorch's single-tensor Adam) over one flat buffer of all agents'
  parameters, one Polyak average over the stacked target critics. Each agent keeps its own
  replay buffer, batches, noise, targets and losses; the summed loss gives each agent
  exactly its own gradient. The arithmetic is the lean update's, operation for operation,
  except that the matrix products are batched ones.

Per K, the two are timed alternately in the same process; the table gives medians over the
repeats of ms per agent-update and the speed-up (single / stacked). SB3's own `SAC.train`
on one model is timed for reference. The replay buffers hold synthetic transitions
(Gaussian observations and rewards, uniform actions, 1% terminal), full (10,000 rows).

Equality: one lean model (seed 0) and two stacks started from its parameters (K = 1, and
K = 8 whose agent 0 it is, with agents 1-7 from seeds 1-7) are fed the same batch indices
and Gaussian noise for agent 0 (the lean update's own draws, replayed); after N = 1, 10,
100, 1000 updates the drift table gives whether agent 0's parameters (actor, critics,
target critics) are bitwise the lean model's, max |Δθ| and ‖Δθ‖₂/‖θ‖₂. `--control` repeats
it with one `F.linear` per agent and critic in place of each `baddbmm`: then agent 0 should
be bitwise the lean model, so that any difference comes from the batched products alone.

    .venv/bin/python benchmarks/bench_seed_batching.py --env docking2d --k 1 4 8 16 32 \
        --updates 200 --repeats 3 --control
"""

# SB3 samples with numpy's legacy global generator; the equality check replays its draws.
# ruff: noqa: NPY002

from __future__ import annotations

import argparse
import gc
import os
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any, cast

import numpy as np
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import DummyVecEnv
from stable_baselines3.sac.policies import LOG_STD_MAX, LOG_STD_MIN
from torch import nn
from torch.nn import functional as F
from torch.optim.adam import adam as adam_update

from rta_ablation.training import RunSpec, algorithms, make_plain_env, resolve_config
from rta_ablation.training.lean_sac import LeanSAC
from rta_ablation.training.sb3_hooks import _LOG_SQRT_2PI

_ALIGN = 16
"""Elements to which each stacked tensor's place in a flat buffer is aligned (as lean_sac)."""

_Layer = tuple[th.Tensor, th.Tensor, bool]
"""One stacked layer: weight (G, out, in), bias (G, 1, out), whether a ReLU follows."""

Noise = Callable[[int], tuple[th.Tensor, th.Tensor]]
"""Gaussian noise of one gradient step: (for the policy's actions, for the next actions),
each of shape (K, batch, action dim)."""


def build_models(env: str, seeds: Sequence[int], lean: bool = True) -> list[SAC]:
    """Models of the spinup preset built by the project, with full synthetic buffers."""
    paths = algorithms.FastPaths(lean_sac_update=lean)
    models = []
    for seed in seeds:
        config, _ = resolve_config(RunSpec(env=env, algo="sac", preset="spinup", seed=seed))
        vec_env = DummyVecEnv([partial(make_plain_env, config)])
        model = algorithms.build_model(config, vec_env, paths=paths)
        assert isinstance(model, SAC) and isinstance(model, LeanSAC) is lean
        model.set_logger(Logger(None, []))
        fill_buffer(model, np.random.default_rng(10_000 + seed))
        models.append(model)
    return models


def fill_buffer(model: SAC, rng: np.random.Generator) -> None:
    """Fill the replay buffer with synthetic transitions (1% of them terminal)."""
    buffer = model.replay_buffer
    assert buffer is not None
    for name in ("observations", "next_observations", "rewards"):
        array = getattr(buffer, name)
        array[:] = rng.normal(size=array.shape)
    buffer.actions[:] = rng.uniform(-1.0, 1.0, size=buffer.actions.shape)
    buffer.dones[:] = rng.random(size=buffer.dones.shape) < 0.01
    buffer.timeouts[:] = 0.0
    buffer.full, buffer.pos = True, 0


def _net_layers(net: nn.Module) -> list[tuple[nn.Linear, bool]]:
    """The `Linear`s of a `Linear` or `Linear`/ReLU `Sequential`, each with whether a ReLU
    follows it."""
    layers: list[tuple[nn.Linear, bool]] = []
    for module in list(net) if isinstance(net, nn.Sequential) else [net]:
        if isinstance(module, nn.Linear):
            layers.append((module, False))
        elif isinstance(module, nn.ReLU) and layers:
            layers[-1] = (layers[-1][0], True)
        else:
            raise ValueError(f"not a Linear/ReLU network: {net}")
    return layers


def _role_groups(model: SAC, role: str) -> list[list[nn.Module]]:
    """The networks of one model's stacked groups of a role: the actor (one group), the
    critics or the target critics (one group per critic)."""
    policy = model.policy
    if role == "actor":
        return [[policy.actor.latent_pi, policy.actor.mu, cast(nn.Module, policy.actor.log_std)]]
    q_networks = policy.critic.q_networks if role == "critic" else policy.critic_target.q_networks
    return [[q] for q in q_networks]


def _group_tensors(nets: Sequence[nn.Module]) -> list[th.Tensor]:
    """The weights and biases of a group's networks, in order (weight, bias, weight, ...)."""
    return [
        t.detach()
        for net in nets
        for linear, _ in _net_layers(net)
        for t in (linear.weight, linear.bias)
    ]


def model_tensors(model: SAC, role: str) -> list[th.Tensor]:
    """One model's weights and biases of a role, in `StackedSAC.agent_tensors`' order."""
    return [t for nets in _role_groups(model, role) for t in _group_tensors(nets)]


class FlatStack:
    """Stacked tensors that are views of one flat buffer (their gradients, of another).

    Args:
        values: the initial stacked tensors.
        requires_grad: make them leaf `Parameter`s whose `.grad` are views of `self.grad`
            (backward passes accumulate into them in place, as in `lean_sac.FlatAdam`).
    """

    def __init__(self, values: Sequence[th.Tensor], requires_grad: bool) -> None:
        offsets, size = [], 0
        for value in values:
            offsets.append(size)
            size += -(-value.numel() // _ALIGN) * _ALIGN
        self.data = th.zeros(size)
        self.grad = th.zeros(size)
        tensors: list[th.Tensor] = []
        for value, offset in zip(values, offsets, strict=True):
            view = self.data[offset : offset + value.numel()].view_as(value)
            view.copy_(value)
            if requires_grad:
                view = nn.Parameter(view)  # aliases the buffer's storage
                view.grad = self.grad[offset : offset + value.numel()].view_as(value)
            tensors.append(view)
        self.tensors = tuple(tensors)


class StackedAdam:
    """PyTorch's single-tensor Adam on a `FlatStack`: per element the arithmetic of one
    Adam per agent (Adam is elementwise; the agents' step counts agree)."""

    def __init__(self, flat: FlatStack, optimizer: th.optim.Optimizer) -> None:
        group = optimizer.param_groups[0]
        assert type(optimizer) is th.optim.Adam and not group["amsgrad"]
        self.flat = flat
        self.exp_avg = th.zeros_like(flat.data)
        self.exp_avg_sq = th.zeros_like(flat.data)
        self.step_count = th.zeros(())
        self.hyper: dict[str, Any] = {
            "beta1": group["betas"][0],
            "beta2": group["betas"][1],
            "lr": group["lr"],
            "weight_decay": group["weight_decay"],
            "eps": group["eps"],
            "maximize": group["maximize"],
        }

    def zero_grad(self) -> None:
        self.flat.grad.zero_()

    def step(self) -> None:
        adam_update(
            [self.flat.data],
            [self.flat.grad],
            [self.exp_avg],
            [self.exp_avg_sq],
            [],
            [self.step_count],
            foreach=False,
            amsgrad=False,
            **self.hyper,
        )


def _mlp(layers: Sequence[_Layer], x: th.Tensor) -> th.Tensor:
    """A stacked MLP: x (G, batch, in) -> (G, batch, out), one baddbmm per layer."""
    for weight, bias, relu in layers:
        x = th.baddbmm(bias, x, weight.transpose(1, 2))
        if relu:
            x = th.relu(x)
    return x


def _mlp_per_group(layers: Sequence[_Layer], x: th.Tensor) -> th.Tensor:
    """`_mlp` with one `F.linear` per group, the lean update's products (the control)."""
    for weight, bias, relu in layers:
        x = th.stack([F.linear(x[g], weight[g], bias[g, 0]) for g in range(len(weight))])
        if relu:
            x = th.relu(x)
    return x


class StackedSAC:
    """K SAC agents' gradient updates run as one: stacked parameters, batched products.

    Starts from copies of the models' current parameters (fresh Adam moments, as new
    models) and of their replay buffers; the models themselves are not changed.

    Args:
        models: the agents' models (of one architecture).
        seed: seed of the batch indices and noise that `train` draws.
        batched: run each layer as one batched product; False runs one `F.linear` per agent
            and critic, the lean update's products, as a control of the rest of the
            arithmetic.
    """

    def __init__(self, models: Sequence[SAC], seed: int = 0, batched: bool = True) -> None:
        first = models[0]
        self.mlp = _mlp if batched else _mlp_per_group
        self.k = len(models)
        self.n_critics = len(first.policy.critic.q_networks)
        self.gamma = first.gamma
        self.tau = first.tau
        self.ent_coef = first.ent_coef_tensor
        self.epsilon = first.actor.action_dist.epsilon
        assert first.ent_coef_optimizer is None and first.target_update_interval == 1
        self.rng = np.random.default_rng(seed)

        self.actor = self._stack(models, "actor")
        self.critic = self._stack(models, "critic")
        self.target = self._stack(models, "target")
        self.actor_adam = StackedAdam(self.actor, first.actor.optimizer)
        self.critic_adam = StackedAdam(self.critic, first.critic.optimizer)

        actor_nets = _role_groups(first, "actor")[0]
        per_net = [[relu for _, relu in _net_layers(net)] for net in actor_nets]
        layers = self._layers(self.actor.tensors, [relu for relus in per_net for relu in relus])
        n_latent, n_mu = len(per_net[0]), len(per_net[1])
        self.latent_pi = layers[:n_latent]
        self.mu = layers[n_latent : n_latent + n_mu]
        self.log_std = layers[n_latent + n_mu :]
        critic_net = _role_groups(first, "critic")[0][0]
        critic_relus = [relu for _, relu in _net_layers(critic_net)]
        self.critics = self._layers(self.critic.tensors, critic_relus)
        frozen = tuple(t.detach() for t in self.critic.tensors)
        self.frozen_critics = self._layers(frozen, critic_relus)
        self.targets = self._layers(self.target.tensors, critic_relus)

        buffers = [m.replay_buffer for m in models]
        assert all(b is not None and b.n_envs == 1 and b.full for b in buffers)
        self.rows = first.replay_buffer.buffer_size  # type: ignore[union-attr]

        def rows(name: str) -> th.Tensor:
            arrays = [getattr(b, name).reshape(self.rows, -1) for b in buffers]
            return th.from_numpy(np.concatenate(arrays)).float()

        self.observations = rows("observations")
        self.next_observations = rows("next_observations")
        self.actions = rows("actions")
        self.rewards = rows("rewards")
        self.dones = rows("dones")
        self.timeouts = rows("timeouts")
        self.row_offsets = (th.arange(self.k) * self.rows).view(1, self.k, 1)
        self.action_dim = self.actions.shape[1]

    @staticmethod
    def _stack(models: Sequence[SAC], role: str) -> FlatStack:
        """The role's tensors of all groups (agent-major: agent k's critic q is group
        k·n_critics + q), stacked: weights (G, out, in), biases (G, 1, out)."""
        groups = [_group_tensors(nets) for m in models for nets in _role_groups(m, role)]
        values = [th.stack([g[i] for g in groups]) for i in range(len(groups[0]))]
        values = [v if i % 2 == 0 else v.unsqueeze(1) for i, v in enumerate(values)]
        return FlatStack(values, requires_grad=role != "target")

    @staticmethod
    def _layers(tensors: Sequence[th.Tensor], relus: Sequence[bool]) -> tuple[_Layer, ...]:
        assert len(tensors) == 2 * len(relus)
        return tuple((tensors[2 * i], tensors[2 * i + 1], relu) for i, relu in enumerate(relus))

    def _action_log_prob(self, obs: th.Tensor, eps: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """SB3's squashed-Gaussian sample and log π (as lean_sac's `_action_log_prob`)."""
        latent = self.mlp(self.latent_pi, obs)
        mean = self.mlp(self.mu, latent)
        log_std = th.clamp(self.mlp(self.log_std, latent), LOG_STD_MIN, LOG_STD_MAX)
        std = log_std.exp()
        gaussian = mean + eps * std
        actions = th.tanh(gaussian)
        log_prob = -((gaussian - mean) ** 2) / (2 * std**2) - std.log() - _LOG_SQRT_2PI
        log_prob = log_prob.sum(dim=2, keepdim=True) - th.sum(
            th.log(1 - actions**2 + self.epsilon), dim=2, keepdim=True
        )
        return actions, log_prob

    def _q(self, layers: Sequence[_Layer], x: th.Tensor) -> th.Tensor:
        """All agents' critics on their inputs: x (K, batch, in) -> (K, n_critics, batch, 1)."""
        k, batch, n = x.shape
        x = x.unsqueeze(1).expand(k, self.n_critics, batch, n).reshape(-1, batch, n)
        return self.mlp(layers, x).view(k, self.n_critics, batch, 1)

    def train(
        self,
        gradient_steps: int,
        batch_size: int,
        indices: th.Tensor | None = None,
        noise: Noise | None = None,
    ) -> None:
        """`gradient_steps` updates of every agent.

        Args:
            indices: buffer rows of shape (steps, K, batch); None draws them.
            noise: the Gaussian noise of each step; None draws it.
        """
        k, batch = self.k, batch_size
        if indices is None:
            indices = th.from_numpy(self.rng.integers(0, self.rows, (gradient_steps, k, batch)))
        index = (indices + self.row_offsets).view(-1)

        def gather(rows: th.Tensor) -> th.Tensor:
            return rows.index_select(0, index).view(gradient_steps, k, batch, -1)

        dones = gather(self.dones) * (1 - gather(self.timeouts))
        observations = gather(self.observations)
        actions = gather(self.actions)
        next_observations = gather(self.next_observations)
        discounts = (1 - dones) * self.gamma
        rewards = gather(self.rewards)
        ent_coef = self.ent_coef

        for step in range(gradient_steps):
            if noise is None:
                eps = th.empty((2, k, batch, self.action_dim)).normal_()
                eps_pi, eps_next = eps[0], eps[1]
            else:
                eps_pi, eps_next = noise(step)
            obs, next_obs = observations[step], next_observations[step]
            actions_pi, log_prob = self._action_log_prob(obs, eps_pi)

            with th.no_grad():
                next_actions, next_log_prob = self._action_log_prob(next_obs, eps_next)
                next_q = self._q(self.targets, th.cat([next_obs, next_actions], dim=2))
                next_q = th.min(next_q, dim=1).values - ent_coef * next_log_prob
                target_q = rewards[step] + discounts[step] * next_q

            q = self._q(self.critics, th.cat([obs, actions[step]], dim=2))
            # Per agent and critic the MSE; per agent 0.5·Σ_critics; summed over agents, so
            # that each agent's parameters get exactly their own loss's gradient.
            mse = F.mse_loss(q, target_q.unsqueeze(1).expand_as(q), reduction="none")
            per_critic = mse.mean(dim=(2, 3))
            critic_loss = (0.5 * per_critic.sum(dim=1)).sum()
            self.critic_adam.zero_grad()
            critic_loss.backward()
            self.critic_adam.step()

            q_pi = self._q(self.frozen_critics, th.cat([obs, actions_pi], dim=2))
            min_q_pi = th.min(q_pi, dim=1).values
            actor_loss = (ent_coef * log_prob - min_q_pi).mean(dim=(1, 2)).sum()
            self.actor_adam.zero_grad()
            actor_loss.backward()
            self.actor_adam.step()

            with th.no_grad():
                self.target.data.mul_(1 - self.tau)
                th.add(self.target.data, self.critic.data, alpha=self.tau, out=self.target.data)

    def agent_tensors(self, agent: int, role: str) -> list[th.Tensor]:
        """Agent `agent`'s weights and biases of a role, in `model_tensors`' order."""
        flat = {"actor": self.actor, "critic": self.critic, "target": self.target}[role]
        per_agent = 1 if role == "actor" else self.n_critics
        return [
            t.detach()[g] if i % 2 == 0 else t.detach()[g, 0]
            for g in range(agent * per_agent, (agent + 1) * per_agent)
            for i, t in enumerate(flat.tensors)
        ]


ROLES = ("actor", "critic", "target")


Difference = tuple[bool, float, float]
"""(bitwise equal, max |Δθ|, ‖Δθ‖₂ / ‖θ‖₂) of two agents' parameters."""


def _difference(mine: Sequence[th.Tensor], theirs: Sequence[th.Tensor]) -> Difference:
    a = th.cat([t.reshape(-1) for t in mine])
    b = th.cat([t.reshape(-1) for t in theirs])
    delta = (a - b).abs()
    return th.equal(a, b), float(delta.max()), float(delta.norm() / b.norm())


def difference(model: SAC, stacked: StackedSAC, agent: int) -> Difference:
    """A model's parameters (actor, critics, target critics) against a stacked agent's."""
    mine = [t for role in ROLES for t in stacked.agent_tensors(agent, role)]
    return _difference(mine, [t for role in ROLES for t in model_tensors(model, role)])


def stack_difference(a: StackedSAC, b: StackedSAC, agent: int) -> Difference:
    """Agent `agent` of two stacks."""
    mine = [t for role in ROLES for t in a.agent_tensors(agent, role)]
    return _difference(mine, [t for role in ROLES for t in b.agent_tensors(agent, role)])


def _replayed(eps: th.Tensor) -> Noise:
    """The noise of each step from `eps` of shape (steps, pi/next, K, batch, action dim)."""
    return lambda step: (eps[step, 0], eps[step, 1])


def drift(
    env: str, checkpoints: Sequence[int], batch: int, k_big: int, batched: bool = True
) -> list[str]:
    """The equality and drift table: agent 0 of stacks of 1 and of `k_big` agents against
    the lean update of the same model fed the same batches and noise."""
    models = build_models(env, range(k_big))
    reference = models[0]
    solo = StackedSAC(models[:1], batched=batched)
    big = StackedSAC(models, batched=batched)
    rows, action_dim = solo.rows, solo.action_dim
    other_rng = np.random.default_rng(7)
    other_noise = th.Generator().manual_seed(7)
    heads = ["K=1 vs lean", f"K={k_big} agent 0 vs lean", f"K={k_big} agent 0 vs K=1"]
    lines = [
        f"{'N':>5} | " + " | ".join(f"{head:>32}" for head in heads),
        f"{'':>5} | " + " | ".join(f"{'bitwise  max|Δθ|  ‖Δθ‖/‖θ‖':>32}" for _ in heads),
    ]
    done = 0
    for total in checkpoints:
        steps = total - done
        np_state, th_state = np.random.get_state(), th.get_rng_state()
        reference.train(gradient_steps=steps, batch_size=batch)
        # Replay the lean update's draws: the rows of all steps in one call, then per step
        # the noise of the policy's actions and of the next actions.
        np.random.set_state(np_state)
        th.set_rng_state(th_state)
        rows0 = th.from_numpy(np.random.randint(0, rows, size=steps * batch))
        rows0 = rows0.view(steps, 1, batch)
        eps0 = th.stack(
            [
                th.stack([th.empty((batch, action_dim)).normal_() for _ in range(2)])
                for _ in range(steps)
            ]
        ).unsqueeze(2)  # (steps, pi/next, 1, batch, action dim)
        solo.train(steps, batch, rows0, _replayed(eps0))
        others = th.from_numpy(other_rng.integers(0, rows, (steps, k_big - 1, batch)))
        eps_others = th.randn((steps, 2, k_big - 1, batch, action_dim), generator=other_noise)
        big.train(
            steps, batch, th.cat([rows0, others], dim=1), _replayed(th.cat([eps0, eps_others], 2))
        )
        done = total
        cells = [
            difference(reference, solo, 0),
            difference(reference, big, 0),
            stack_difference(big, solo, 0),
        ]
        lines.append(
            f"{total:>5} | " + " | ".join(f"{eq!s:>9} {d:>11.3e} {r:>10.3e}" for eq, d, r in cells)
        )
        print(lines[-1], flush=True)
    return lines


def _timed(run: Callable[[], None]) -> float:
    gc.collect()
    t0 = time.perf_counter()
    run()
    return time.perf_counter() - t0


def timings(
    env: str, ks: Sequence[int], updates: int, per_call: int, batch: int, repeats: int
) -> list[str]:
    """The table of ms per agent-update, single (lean) vs stacked, per K; and SB3's."""
    calls = updates // per_call
    models = build_models(env, range(100, 100 + max(ks)))
    for model in models:  # warm-up (the lean update builds its flat buffers on first use)
        model.train(gradient_steps=per_call, batch_size=batch)

    lines = [
        f"{'K':>3} | {'single ms/agent-upd':>19} | {'stacked ms/agent-upd':>20} | "
        f"{'speed-up':>8} | per-repeat speed-ups"
    ]
    for k in ks:
        group = models[:k]
        stacked = StackedSAC(group, seed=k)
        stacked.train(per_call, batch)  # warm-up

        def single(group: Sequence[SAC] = group) -> None:
            for _ in range(calls):
                for model in group:
                    model.train(gradient_steps=per_call, batch_size=batch)

        def together(stacked: StackedSAC = stacked) -> None:
            for _ in range(calls):
                stacked.train(per_call, batch)

        singles: list[float] = []
        stackeds: list[float] = []
        for repeat in range(repeats):
            order: list[tuple[list[float], Callable[[], None]]] = [
                (singles, single),
                (stackeds, together),
            ]
            for results, run in order if repeat % 2 == 0 else order[::-1]:
                results.append(_timed(run) / (k * calls * per_call) * 1e3)
            print(
                f"K={k:>2} repeat {repeat}: single {singles[-1]:.3f}, stacked "
                f"{stackeds[-1]:.3f} ms/agent-update ({os.getloadavg()[0]:.2f} load)",
                flush=True,
            )
        ratios = [a / b for a, b in zip(singles, stackeds, strict=True)]
        s, t = statistics.median(singles), statistics.median(stackeds)
        lines.append(
            f"{k:>3} | {s:>19.3f} | {t:>20.3f} | {s / t:>7.2f}x | "
            + " ".join(f"{r:.2f}" for r in ratios)
        )

    sb3 = build_models(env, [100], lean=False)[0]
    sb3.train(gradient_steps=per_call, batch_size=batch)  # warm-up
    sb3_ms: list[float] = []
    lean_ms: list[float] = []
    for _ in range(repeats):
        for results, model in ((sb3_ms, sb3), (lean_ms, models[0])):

            def run(model: SAC = model) -> None:
                for _ in range(calls):
                    model.train(gradient_steps=per_call, batch_size=batch)

            results.append(_timed(run) / (calls * per_call) * 1e3)
    s, t = statistics.median(sb3_ms), statistics.median(lean_ms)
    lines.append(
        f"reference, one model: SB3 SAC.train {s:.3f} ms/update, lean {t:.3f} ms/update "
        f"(lean/SB3 speed {s / t:.2f}x)"
    )
    return lines


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} CPUs"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="docking2d", choices=("docking2d", "docking3d"))
    parser.add_argument("--k", type=int, nargs="+", default=[1, 4, 8, 16, 32])
    parser.add_argument("--updates", type=int, default=200, help="per agent and repeat")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--per-call", type=int, default=50, help="gradient steps per call")
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--drift", type=int, nargs="*", default=[1, 10, 100, 1000])
    parser.add_argument("--drift-k", type=int, default=8)
    parser.add_argument(
        "--control",
        action="store_true",
        help="also run the drift table with per-agent F.linear products instead of baddbmm",
    )
    parser.add_argument("--skip-timing", action="store_true")
    args = parser.parse_args(argv)
    if args.updates % args.per_call:
        parser.error("--updates must be a multiple of --per-call")
    th.set_num_threads(1)
    print(
        f"{args.env}: torch {th.__version__}, 1 thread; {_load()}; "
        f"{args.updates} updates per agent and repeat in calls of {args.per_call}, "
        f"batch {args.batch_size}, {args.repeats} repeats",
        flush=True,
    )
    lines: list[str] = []
    if args.drift:
        lines += ["", "equality and drift (agent 0's actor, critics and target critics):"]
        lines += drift(args.env, args.drift, args.batch_size, args.drift_k)
    if args.drift and args.control:
        lines += ["", "control: the same with per-agent F.linear products (no baddbmm):"]
        lines += drift(args.env, args.drift, args.batch_size, args.drift_k, batched=False)
    if not args.skip_timing:
        lines += ["", f"medians of {args.repeats} alternating repeats (single: LeanSAC.train):"]
        lines += timings(
            args.env, args.k, args.updates, args.per_call, args.batch_size, args.repeats
        )
    lines.append(f"\n{args.env}: done; {_load()}")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The fast paths a model is built with (a module without torch, so that light modules can
name the default)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class FastPaths:
    """The implementations a model is built with that give bitwise SB3's own results
    (tested); all on by default. Benchmarks and tests turn one off to compare.

    Attributes:
        lean_sac_update: SAC trains with `lean_sac.LeanSAC`'s gradient update: SB3's
            arithmetic and random draws without its per-step overhead, the same parameters
            after the same steps. False: SB3's `SAC.train()`.
        lean_forward: PPO rollouts use `sb3_hooks.install_lean_forward`: the same operations
            as SB3's policy forward pass without its module-call overhead. False: SB3's.
    """

    lean_sac_update: bool = True
    lean_forward: bool = True


FAST = FastPaths()
"""Every fast path on: what runs use."""

__all__ = ["FAST", "FastPaths"]

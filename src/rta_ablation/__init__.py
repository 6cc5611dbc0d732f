"""rta-ablation: how run time assurance filters change the training of RL agents."""

from rta_ablation.envs.registration import register_envs

__version__ = "0.1.0"

register_envs()

__all__ = ["__version__", "register_envs"]

# PPO on docking2d, flavour spinup: the paper's PPO table with Spinning Up's semantics
# (separate actor/critic learning rates, critic trained for all updates after the KL stop,
# reward-to-go value targets, no gradient clipping, log_std_init -0.5, PyTorch init).
# See docs/training.md.
name: spinup
algo: ppo
env: docking2d
total_timesteps: 1056400
evaluation: {every: 10564, episodes: 10, final_episodes: 100, at_start: true, seed_offset: 1000000,
  batched: true, vectorised: true}
ppo:
  style: spinup
  n_steps: 10564
  batch_size: null
  n_epochs: 34
  gamma: 0.988633
  gae_lambda: 0.904496
  clip_range: 0.2
  learning_rate: 0.001344
  critic_learning_rate: 0.001344
  target_kl: 0.01
  max_grad_norm: null
  ent_coef: 0.0
  vf_coef: 0.5
  normalize_advantage: true
  net_arch_pi: [64, 64]
  net_arch_vf: [64, 64]
  activation: tanh
  log_std_init: -0.5
  ortho_init: false
sac: null

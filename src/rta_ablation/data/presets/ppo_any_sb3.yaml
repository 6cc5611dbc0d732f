# PPO on any env the study has no preset for (a user's own), flavour sb3:
# stable-baselines3's own defaults (the config dataclasses' defaults; a test keeps them
# equal) and a budget of 100k steps. See docs/training.md.
name: sb3
algo: ppo
env: any
total_timesteps: 100000
evaluation: {every: 10000, episodes: 10, final_episodes: 100, at_start: true, seed_offset: 1000000,
  batched: true, vectorised: true}
ppo:
  style: sb3
  n_steps: 2048
  batch_size: 64
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  learning_rate: 0.0003
  critic_learning_rate: null
  target_kl: null
  max_grad_norm: 0.5
  ent_coef: 0.0
  vf_coef: 0.5
  normalize_advantage: true
  net_arch_pi: [64, 64]
  net_arch_vf: [64, 64]
  activation: tanh
  log_std_init: 0.0
  ortho_init: true
sac: null

# SAC on any env the study has no preset for (a user's own), flavour sb3:
# stable-baselines3's own defaults (the config dataclasses' defaults; a test keeps them
# equal) and a budget of 100k steps. See docs/training.md.
name: sb3
algo: sac
env: any
total_timesteps: 100000
evaluation: {every: 10000, episodes: 10, final_episodes: 100, at_start: true, seed_offset: 1000000,
  batched: true, vectorised: true}
ppo: null
sac:
  learning_rate: 0.0003
  buffer_size: 1000000
  learning_starts: 100
  start_steps: null
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  ent_coef: auto
  train_freq: 1
  gradient_steps: 1
  net_arch: [256, 256]
  activation: relu

# SAC on docking2d, flavour sb3: the paper's SAC table (hparams.tex) on plain stable-baselines3.
# 'update after 1' = learning_starts 1, which in SB3 also ends the random warm-up after 1 step;
# one gradient step per env step. See docs/training.md.
name: sb3
algo: sac
env: docking2d
total_timesteps: 1000000
evaluation: {every: 1000, episodes: 10, final_episodes: 100, at_start: true, seed_offset: 1000000,
  batched: true, vectorised: true}
ppo: null
sac:
  learning_rate: 0.001
  buffer_size: 10000
  learning_starts: 1
  start_steps: null
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  ent_coef: 0.2
  train_freq: 1
  gradient_steps: 1
  net_arch: [64, 64]
  activation: relu

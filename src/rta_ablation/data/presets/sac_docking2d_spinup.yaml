# SAC on docking2d, flavour spinup: the paper's SAC table with Spinning Up's semantics:
# uniform random actions for the first start_steps = 10000 steps (Spinning Up's default; the
# paper does not list it), updates after step 1, 50 gradient steps every 50 env steps.
# See docs/training.md.
name: spinup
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
  start_steps: 10000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  ent_coef: 0.2
  train_freq: 50
  gradient_steps: 50
  net_arch: [64, 64]
  activation: relu

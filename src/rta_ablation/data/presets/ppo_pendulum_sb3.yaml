# PPO on pendulum, flavour sb3: the paper's PPO table (hparams.tex) on plain stable-baselines3.
# One optimizer with the actor learning rate; SB3 defaults elsewhere (gradient clip 0.5,
# orthogonal init, log_std_init 0, KL stop ends the whole update). See docs/training.md.
name: sb3
algo: ppo
env: pendulum
total_timesteps: 400000
evaluation: {every: 4000, episodes: 10, final_episodes: 100, at_start: true, seed_offset: 1000000,
  batched: true, vectorised: true}
ppo:
  style: sb3
  n_steps: 4000
  batch_size: null
  n_epochs: 80
  gamma: 0.0
  gae_lambda: 0.0
  clip_range: 0.2
  learning_rate: 0.0003
  critic_learning_rate: null
  target_kl: 0.01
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

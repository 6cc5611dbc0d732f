# Screen of the preset on a short budget (20 PPO epochs, 211,280 steps; the paper trains
# 100): the act3 task variant with preset sb3, one seed: docs/reproduction.md, "Screen".
name: screen_sb3
preset: sb3
rta_profile: paper
task_variant: act3
seeds: [1630]
overrides:
  total_timesteps: 211280
  evaluation.every: 52820
  evaluation.final_episodes: 50
blocks:
  - env: docking2d
    algo: ppo
    rta: explicit_simplex
    config: [baseline, rta_punishment]

# Screen of the docking task's readings on a short budget (20 PPO epochs, 211,280 steps;
# the paper trains 100), preset sb3, one seed: docs/reproduction.md, "Screen".
name: screen_sb3
preset: sb3
rta_profile: paper
seeds: [1630]
overrides:
  total_timesteps: 211280
  evaluation.every: 52820
  evaluation.final_episodes: 50
blocks:
  - &literal
    env: docking2d
    algo: ppo
    rta: explicit_simplex
    config: [baseline, rta_punishment]
    overrides: {task_variant: literal}
  - <<: *literal
    overrides: {task_variant: act3}

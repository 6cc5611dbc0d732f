# Study: dependence on the RTA against the punishment level (docs/studies.md).
# Pendulum, PPO (Spinning Up preset, as the paper grid's pendulum PPO), RTA punishment with
# the implicit simplex at four punishment levels, 2 seeds, 12,000 steps per run (3 PPO
# updates): 3% of the paper's 400,000 (far below its budget).
name: study_punishment_level
preset: spinup
rta_profile: paper
# Keeps the finished runs' ids (literal was the default then; the pendulum's task is the same).
task_variant: literal
seeds: [1630, 2241]
overrides:
  total_timesteps: 12000
  evaluation.every: 4000
  evaluation.episodes: 5
  evaluation.final_episodes: 30
blocks:
  - env: pendulum
    algo: ppo
    rta: implicit_simplex
    config: rta_punishment
    punishment_scale: [0.25, 1, 4, 16]

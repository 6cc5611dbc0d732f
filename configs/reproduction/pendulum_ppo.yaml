# The pendulum PPO learning check of the README at the paper's budget (400k steps), preset
# spinup, 3 seeds: docs/reproduction.md.
name: reproduction_pendulum_ppo
preset: spinup
rta_profile: paper
# Keeps the finished runs' ids (literal was the default then; the pendulum's task is the same).
task_variant: literal
seeds: [1630, 2241, 2320]
blocks:
  - env: pendulum
    algo: ppo
    rta: implicit_simplex
    config: baseline

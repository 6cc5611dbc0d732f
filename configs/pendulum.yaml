# The pendulum slice of the paper's grid at full budget: implicit simplex, PPO and SAC,
# 4 configurations, the paper's 10 seeds (80 agents).
name: pendulum
preset: sb3
rta_profile: paper
# Keeps the finished runs' ids (literal was the default then; the pendulum's task is the same).
task_variant: literal
seeds: [1630, 2241, 2320, 2990, 3281, 4930, 5640, 8005, 9348, 9462]
blocks:
  - env: pendulum
    algo: [ppo, sac]
    rta: implicit_simplex
    config: [baseline, rta_no_punishment, rta_punishment, rta_corrected_action]

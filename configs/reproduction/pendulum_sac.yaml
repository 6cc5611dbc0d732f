# The SAC pendulum slice of docs/reproduction.md at the paper's budget (16,000 steps),
# preset spinup: the four configurations with the implicit simplex, 3 seeds.
name: reproduction_pendulum_sac
preset: spinup
rta_profile: paper
# Keeps the finished runs' ids (literal was the default then; the pendulum's task is the same).
task_variant: literal
seeds: [1630, 2241, 2320]
blocks:
  - env: pendulum
    algo: sac
    rta: implicit_simplex
    config: [baseline, rta_punishment, rta_no_punishment, rta_corrected_action]

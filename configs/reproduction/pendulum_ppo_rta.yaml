# The pendulum PPO trainings with the RTA at the paper's budget (400k steps), preset spinup,
# the implicit simplex (the pendulum's filter), 3 seeds: docs/reproduction.md. The cell every
# env x algorithm block needs (rta_punishment) trains first, on all three seeds; the runner
# trains in file order. The baseline cell is configs/reproduction/pendulum_ppo.yaml.
name: reproduction_pendulum_ppo_rta
preset: spinup
rta_profile: paper
# Keeps the finished runs' ids (literal was the default then; the pendulum's task is the same).
task_variant: literal
seeds: [1630, 2241, 2320]
blocks:
  - env: pendulum
    algo: ppo
    rta: implicit_simplex
    config: rta_punishment
  - env: pendulum
    algo: ppo
    rta: implicit_simplex
    config: rta_no_punishment
  - env: pendulum
    algo: ppo
    rta: implicit_simplex
    config: rta_corrected_action

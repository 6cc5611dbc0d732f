# Learning checks at the paper's budgets (not part of CI): PPO baseline on the pendulum
# (400k steps, 3 seeds) and PPO rta_punishment with the explicit simplex on Docking2D
# (about 1M steps, 2 seeds), Spinning Up semantics, under the paper's literal text (the
# README's table; configs/reproduction/ has the act3 reading, docs/reproduction.md).
name: evidence
preset: spinup
rta_profile: paper
task_variant: literal
seeds: [1630, 2241, 2320]
blocks:
  - env: pendulum
    algo: ppo
    rta: implicit_simplex
    config: baseline
  - env: docking2d
    algo: ppo
    rta: explicit_simplex
    config: rta_punishment
    seeds: [1630, 2241]

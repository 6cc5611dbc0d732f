# A candidate of docs/reproduction.md: preset sb3 instead of spinup at the paper's budget, for
# the cell whose agents lose their docking late in training under spinup (rta_punishment with
# the explicit simplex, task variant act3). Periodic evaluation every 5 PPO epochs, as in
# docking2d_ppo.yaml.
name: reproduction_docking2d_ppo_sb3
preset: sb3
rta_profile: paper
task_variant: act3
seeds: [1630, 2241]
overrides:
  evaluation.every: 52820
blocks:
  - env: docking2d
    algo: ppo
    rta: explicit_simplex
    config: rta_punishment

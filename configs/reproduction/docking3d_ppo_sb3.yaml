# The PPO Docking3D slice of docs/reproduction.md at the paper's budget (1,056,400 steps),
# under the grid's setting (task variant act3, preset sb3): the cells of the Docking2D slice
# (docking2d_ppo_sb3.yaml). Blocks are ordered so that the cells every env x algorithm block
# needs first (baseline evaluated with all four filters, rta_punishment with the explicit
# simplex, two seeds) train first; the runner trains in file order.
# Periodic evaluation every 5 PPO epochs (the final evaluation is the paper's: 100 episodes
# with and 100 without the RTA).
name: reproduction_docking3d_ppo_sb3
preset: sb3
rta_profile: paper
task_variant: act3
seeds: [1630, 2241, 2320]
overrides:
  evaluation.every: 52820
blocks:
  - env: docking3d
    algo: ppo
    rta: [explicit_simplex, implicit_simplex, explicit_asif, implicit_asif]
    config: baseline
    seeds: [1630]
  - env: docking3d
    algo: ppo
    rta: explicit_simplex
    config: rta_punishment
    seeds: [1630]
  - env: docking3d
    algo: ppo
    rta: [explicit_simplex, implicit_simplex, explicit_asif, implicit_asif]
    config: baseline
    seeds: [2241]
  - env: docking3d
    algo: ppo
    rta: explicit_simplex
    config: rta_punishment
    seeds: [2241]
  - env: docking3d
    algo: ppo
    rta: [explicit_simplex, implicit_simplex, explicit_asif, implicit_asif]
    config: [baseline, baseline_punishment, rta_punishment]
  - env: docking3d
    algo: ppo
    rta: explicit_simplex
    config: [rta_no_punishment, rta_corrected_action]

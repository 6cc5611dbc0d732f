# The SAC Docking3D slice of docs/reproduction.md at the paper's budget (1,000,000 steps),
# under the grid's setting (task variant act3, preset spinup): the cells every env x
# algorithm block needs (baseline evaluated with all four filters, rta_punishment with the
# explicit simplex), two seeds, seed by seed, then a third seed (2320); the runner trains in
# file order.
# Periodic evaluation every 10,000 steps instead of the preset's 1,000 (10x thinner; it
# changes nothing in training); the final evaluation is the paper's: 100 episodes with and
# 100 without the RTA.
name: reproduction_docking3d_sac
preset: spinup
rta_profile: paper
task_variant: act3
seeds: [1630, 2241, 2320]
overrides:
  evaluation.every: 10000
blocks:
  - env: docking3d
    algo: sac
    rta: [explicit_simplex, implicit_simplex, explicit_asif, implicit_asif]
    config: baseline
    seeds: [1630]
  - env: docking3d
    algo: sac
    rta: explicit_simplex
    config: rta_punishment
    seeds: [1630]
  - env: docking3d
    algo: sac
    rta: [explicit_simplex, implicit_simplex, explicit_asif, implicit_asif]
    config: baseline
    seeds: [2241]
  - env: docking3d
    algo: sac
    rta: explicit_simplex
    config: rta_punishment
    seeds: [2241]
  - env: docking3d
    algo: sac
    rta: [explicit_simplex, implicit_simplex, explicit_asif, implicit_asif]
    config: baseline
    seeds: [2320]
  - env: docking3d
    algo: sac
    rta: explicit_simplex
    config: rta_punishment
    seeds: [2320]
  # Beyond the required cells: baseline_punishment with the four filters, three seeds
  # trained together as one group (`seeds_per_process`, docs/training.md).
  - env: docking3d
    algo: sac
    rta: [explicit_simplex, implicit_simplex, explicit_asif, implicit_asif]
    config: baseline_punishment
    seeds: [1630, 2241, 2320]
  # rta_no_punishment and rta_corrected_action with the explicit simplex, each one group of
  # three seeds (conclusions 1, 2, 4 and 5).
  - env: docking3d
    algo: sac
    rta: explicit_simplex
    config: rta_no_punishment
    seeds: [1630, 2241, 2320]
  - env: docking3d
    algo: sac
    rta: explicit_simplex
    config: rta_corrected_action
    seeds: [1630, 2241, 2320]

# The SAC Docking2D slice of docs/reproduction.md at the paper's budget (1,000,000 steps),
# under the grid's setting (task variant act3, preset spinup). Blocks are ordered so that
# the cells every env x algorithm block needs first (baseline evaluated with all four
# filters, rta_punishment with the explicit simplex) train first, seed by seed; the runner
# trains in file order.
# Periodic evaluation every 10,000 steps instead of the preset's 1,000 (10x thinner; it
# changes nothing in training); the final evaluation is the paper's: 100 episodes with and
# 100 without the RTA.
name: reproduction_docking2d_sac
preset: spinup
rta_profile: paper
task_variant: act3
seeds: [1630, 2241, 2320]
overrides:
  evaluation.every: 10000
blocks:
  - env: docking2d
    algo: sac
    rta: [explicit_simplex, implicit_simplex, explicit_asif, implicit_asif]
    config: baseline
    seeds: [1630, 2241, 2320]
  - env: docking2d
    algo: sac
    rta: explicit_simplex
    config: rta_punishment
    seeds: [1630, 2241, 2320]
  - env: docking2d
    algo: sac
    rta: [explicit_simplex, implicit_simplex, explicit_asif, implicit_asif]
    config: baseline_punishment
    seeds: [1630, 2241, 2320]
  - env: docking2d
    algo: sac
    rta: implicit_simplex
    config: rta_punishment
    seeds: [1630, 2241, 2320]
  - env: docking2d
    algo: sac
    rta: explicit_simplex
    config: rta_no_punishment
    seeds: [1630, 2241, 2320]
  # Beyond the required cells, each trained as one group of three seeds
  # (`seeds_per_process`, docs/training.md): rta_corrected_action with the explicit simplex
  # (conclusions 2 and 4 against PPO's cell), rta_punishment with the explicit ASIF
  # (conclusions 3 and 4).
  - env: docking2d
    algo: sac
    rta: explicit_simplex
    config: rta_corrected_action
    seeds: [1630, 2241, 2320]
  - env: docking2d
    algo: sac
    rta: explicit_asif
    config: rta_punishment
    seeds: [1630, 2241, 2320]

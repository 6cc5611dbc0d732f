# The PPO Docking2D slice of docs/reproduction.md under preset sb3 instead of spinup, at the
# paper's budget: the same cells as docking2d_ppo.yaml. Under spinup the rta_punishment agents
# lose their docking late in training; this file tests whether the sb3 preset keeps it.
# Periodic evaluation every 5 PPO epochs, as in docking2d_ppo.yaml.
name: reproduction_docking2d_ppo_sb3
preset: sb3
rta_profile: paper
task_variant: act3
seeds: [1630, 2241, 2320]
overrides:
  evaluation.every: 52820
blocks:
  - env: docking2d
    algo: ppo
    rta: [explicit_simplex, implicit_simplex, explicit_asif, implicit_asif]
    config: [baseline, baseline_punishment, rta_punishment]
  - env: docking2d
    algo: ppo
    rta: explicit_simplex
    config: [rta_no_punishment, rta_corrected_action]

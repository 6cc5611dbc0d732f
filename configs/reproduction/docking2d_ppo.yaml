# The PPO Docking2D slice of the paper at the paper's budget (1,056,400 steps), task variant
# act3 (docs/reproduction.md): the explicit simplex with all five configurations,
# baseline and baseline_punishment evaluated with all four filters, rta_punishment with all
# four filters. Periodic evaluation every 5 PPO epochs (the final evaluation is the paper's:
# 100 episodes with and 100 without the RTA).
name: reproduction_docking2d_ppo
preset: spinup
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

# PPO Docking2D `baseline` on the seven of the paper's ten seeds that docking2d_ppo_sb3.yaml
# does not train, at the paper's budget, under the grid's setting (task variant act3, preset
# sb3), each agent evaluated without the RTA and with the four filters. The paper's pooled
# success without RTA is 0.47 where our first three seeds dock in 91-100 % of episodes: this
# file tests whether the paper's mean could be some seeds never docking.
# Periodic evaluation every 5 PPO epochs, as in docking2d_ppo_sb3.yaml.
name: reproduction_docking2d_ppo_sb3_seeds
preset: sb3
rta_profile: paper
task_variant: act3
seeds: [2990, 3281, 4930, 5640, 8005, 9348, 9462]
overrides:
  evaluation.every: 52820
blocks:
  - env: docking2d
    algo: ppo
    rta: [explicit_simplex, implicit_simplex, explicit_asif, implicit_asif]
    config: baseline

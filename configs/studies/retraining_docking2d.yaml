# Study: the retraining comparison of retraining.yaml on 2D docking (docs/studies.md).
# PPO with the grid's docking setting (preset sb3, task variant act3), RTA punishment with
# the explicit and the implicit simplex, 2 seeds, 158,460 steps in all (15 PPO epochs, 15%
# of the paper's 1,056,400: far below its budget). The retrained arm trains without the RTA
# for 10 epochs and with it for the last 5; one `baseline` training serves both filters.
name: study_retraining_docking2d
preset: sb3
rta_profile: paper
task_variant: act3
seeds: [1630, 2241]
overrides:
  evaluation.every: 52820
  evaluation.episodes: 5
  evaluation.final_episodes: 30
blocks:
  - name: from_start
    env: docking2d
    algo: ppo
    rta: [explicit_simplex, implicit_simplex]
    config: rta_punishment
    overrides: {total_timesteps: 158460}
  - name: pretrain
    env: docking2d
    algo: ppo
    rta: [explicit_simplex, implicit_simplex]
    config: baseline
    overrides: {total_timesteps: 105640}
  - name: retrain_explicit
    env: docking2d
    algo: ppo
    rta: explicit_simplex
    config: rta_punishment
    overrides: {total_timesteps: 52820}
    init_from: {block: pretrain, rta: explicit_simplex}
  - name: retrain_implicit
    env: docking2d
    algo: ppo
    rta: implicit_simplex
    config: rta_punishment
    overrides: {total_timesteps: 52820}
    init_from: {block: pretrain, rta: implicit_simplex}

# A small grid that touches every env, both algorithms, three filters and four
# configurations with 2 seeds, on tiny budgets: a few minutes on 2 cores. Docking episodes
# are cut to 200 steps here (env_overrides) so that evaluations stay short; the numbers it
# produces check the machinery, not the paper's results.
name: smoke
preset: sb3
rta_profile: paper
# literal, not the default act3: under act3 the explicit filters keep only the published
# barrier, looser than the task's speed limit (docs/rta.md), while this grid's test checks
# that every simplex filter keeps every constraint. Tiny budgets learn no docking anyway.
task_variant: literal
seeds: [1630, 2241]
overrides:
  total_timesteps: 1024
  evaluation.every: 512
  evaluation.episodes: 2
  evaluation.final_episodes: 3
blocks:
  - env: pendulum
    algo: ppo
    rta: implicit_simplex
    config: [baseline, rta_punishment, rta_corrected_action]
    overrides: {ppo.n_steps: 512, ppo.n_epochs: 4}
  - env: pendulum
    algo: sac
    rta: implicit_simplex
    config: [baseline, rta_punishment, rta_corrected_action]
  - env: docking2d
    algo: [ppo]
    rta: [explicit_simplex, implicit_asif]
    config: [baseline, rta_no_punishment, rta_punishment]
    overrides: {ppo.n_steps: 512, ppo.n_epochs: 4, env_overrides: {max_steps: 200}}
  - env: docking2d
    algo: [sac]
    rta: [explicit_simplex, implicit_asif]
    config: [baseline, rta_no_punishment, rta_punishment]
    overrides: {env_overrides: {max_steps: 200}}
  - env: docking3d
    algo: ppo
    rta: implicit_simplex
    config: [baseline_punishment, rta_corrected_action]
    overrides: {ppo.n_steps: 512, ppo.n_epochs: 4, env_overrides: {max_steps: 200}}
  - env: docking3d
    algo: sac
    rta: implicit_simplex
    config: [baseline_punishment, rta_corrected_action]
    overrides: {env_overrides: {max_steps: 200}}

# Study: trained with the RTA from the start against trained without it first and retrained
# with it for the last third of the same budget (docs/studies.md). Pendulum, PPO
# (Spinning Up preset), RTA punishment with the implicit simplex, 2 seeds, 24,000 steps in
# all (6% of the paper's 400,000: far below its budget).
name: study_retraining
preset: spinup
rta_profile: paper
# Keeps the finished runs' ids (literal was the default then; the pendulum's task is the same).
task_variant: literal
seeds: [1630, 2241]
overrides:
  evaluation.every: 4000
  evaluation.episodes: 5
  evaluation.final_episodes: 30
blocks:
  - name: from_start
    env: pendulum
    algo: ppo
    rta: implicit_simplex
    config: rta_punishment
    overrides: {total_timesteps: 24000}
  - name: pretrain
    env: pendulum
    algo: ppo
    rta: implicit_simplex
    config: baseline
    overrides: {total_timesteps: 16000}
  - name: retrain
    env: pendulum
    algo: ppo
    rta: implicit_simplex
    config: rta_punishment
    overrides: {total_timesteps: 8000}
    init_from: {block: pretrain}

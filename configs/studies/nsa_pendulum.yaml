# Study: configuration nsa (the paper's configuration 6, Neural Simplex Architecture) against
# configurations 3-5 on SAC pendulum with the implicit simplex, at a budget far below the
# paper's (2,000 of its 16,000 steps), 2 seeds; one block per seed so that every
# configuration of the first seed finishes first. docs/studies.md.
name: nsa_pendulum
preset: sb3
rta_profile: paper
# Keeps the finished runs' ids (literal was the default then; the pendulum's task is the same).
task_variant: literal
overrides:
  total_timesteps: 2000
  evaluation.every: 250
  evaluation.episodes: 5
  evaluation.final_episodes: 10
seeds: [1630, 2241]
blocks:
  - env: pendulum
    algo: sac
    rta: implicit_simplex
    config: [nsa, rta_corrected_action, rta_no_punishment, rta_punishment]
    seeds: [1630]
  - env: pendulum
    algo: sac
    rta: implicit_simplex
    config: [nsa, rta_corrected_action, rta_no_punishment, rta_punishment]
    seeds: [2241]

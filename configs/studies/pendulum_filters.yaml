# Study: the four pendulum filters on one PPO baseline. The agents train without RTA for
# 100k steps (the paper's budget is 400k), 2 seeds; each training is evaluated with every
# filter listed (the runner shares a baseline training among its RTAs). Evaluations are
# cut too: 20 final episodes per filter and without RTA (the paper's preset has 100).
name: pendulum_filters
preset: sb3
rta_profile: paper
# Keeps the finished runs' ids (literal was the default then; the pendulum's task is the same).
task_variant: literal
seeds: [1630, 2241]
overrides:
  total_timesteps: 100000
  evaluation.every: 50000
  evaluation.episodes: 5
  evaluation.final_episodes: 20
blocks:
  - env: pendulum
    algo: ppo
    rta: [explicit_simplex, implicit_simplex, explicit_asif, implicit_asif]
    config: baseline

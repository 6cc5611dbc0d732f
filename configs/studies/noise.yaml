# Evaluation under noise: one small PPO pendulum agent (spinup preset, 24k steps: far below
# the paper's 400k) trained without RTA, evaluated at the end with and without the implicit
# simplex under observation noise, actuation noise and a heavier/lighter, longer/shorter
# pendulum. The filter keeps the nominal model throughout (docs/studies.md). More
# seeds (e.g. [1630, 2241, 2320]) give the figure its bootstrap intervals over seeds.
name: study_noise
preset: spinup
rta_profile: paper
task_variant: literal
seeds: [1630]
overrides:
  total_timesteps: 24000
  evaluation.every: 12000
  evaluation.final_episodes: 20
  evaluation.noise:
    # observation noise (obs = [cos θ, sin θ, ω], one std for all three components)
    - {obs_std: 0.05}
    - {obs_std: 0.1}
    - {obs_std: 0.2}
    - {obs_std: 0.4}
    # actuation noise on the executed torque (N·m; the bound is 15)
    - {action_std: 1.0}
    - {action_std: 2.0}
    - {action_std: 4.0}
    - {action_std: 8.0}
    # the plant's mass and length (× nominal); the filter predicts with m = l = 1
    - {params: {mass: 0.8}}
    - {params: {mass: 1.25}}
    - {params: {mass: 1.5}}
    - {params: {mass: 2.0}}
    - {params: {length: 0.8}}
    - {params: {length: 1.25}}
    - {params: {length: 1.5}}
    - {params: {length: 2.0}}
blocks:
  - env: pendulum
    algo: ppo
    rta: implicit_simplex
    config: baseline

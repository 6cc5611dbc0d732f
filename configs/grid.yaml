# The paper's grid: 880 agents (640 trainings: baseline and baseline_punishment train once
# per env, algorithm and seed and are evaluated with each RTA). Paper budgets from the presets.
# Docking under the act3 task variant (the reading that reproduces the paper's docking cells,
# docs/reproduction.md); `task_variant: literal` runs the paper's text instead.
# Presets: spinup (the paper's hyperparameter table is Spinning Up's, docs/training.md) for the
# pendulum and for SAC; sb3 for PPO docking, where spinup's agents trained with the RTA lose
# their docking late in training and sb3's keep it (docs/reproduction.md, "At the paper's
# budget"). `preset: spinup` in the PPO docking block gives spinup everywhere.
# SAC evaluates with actions sampled from its policy (`evaluation.actions: sampled`): the
# reading the paper's SAC numbers follow (docs/reproduction.md, "Which evaluation reading the
# paper's numbers follow"); PPO keeps deterministic actions, the two readings being alike
# there. Remove the SAC blocks' overrides for deterministic SAC evaluations.
# Evaluations run one forward pass per lockstep for all running episodes, and for all the
# seeds of a SAC group (`evaluation.forward: batched`): the grid's evaluations cost about half
# as much, and their rows differ from the bitwise per-row pass in the last bits (returns within
# a few 1e-6, every episode's outcome the same in the benchmarks; docs/training.md, "A batched
# forward pass"). `evaluation.forward: per_row` here gives the bitwise rows. The pendulum
# blocks keep `per_row`: under the implicit simplex the pendulum's returns move by up to 0.3 %
# with the last bits of the actions (docs/training.md), and its evaluations cost little.
name: paper
preset: spinup
rta_profile: paper
task_variant: act3
overrides: {evaluation.forward: batched}
seeds: [1630, 2241, 2320, 2990, 3281, 4930, 5640, 8005, 9348, 9462]
blocks:
  - env: pendulum
    algo: ppo
    overrides: {evaluation.forward: per_row}
    rta: implicit_simplex
    config: [baseline, rta_no_punishment, rta_punishment, rta_corrected_action]
  - env: pendulum
    algo: sac
    overrides: {evaluation.actions: sampled, evaluation.forward: per_row}
    rta: implicit_simplex
    config: [baseline, rta_no_punishment, rta_punishment, rta_corrected_action]
  - env: [docking2d, docking3d]
    algo: ppo
    preset: sb3
    rta: [explicit_simplex, implicit_simplex, explicit_asif, implicit_asif]
    config: [baseline, baseline_punishment, rta_no_punishment, rta_punishment,
             rta_corrected_action]
  - env: [docking2d, docking3d]
    algo: sac
    overrides: {evaluation.actions: sampled}
    rta: [explicit_simplex, implicit_simplex, explicit_asif, implicit_asif]
    config: [baseline, baseline_punishment, rta_no_punishment, rta_punishment,
             rta_corrected_action]

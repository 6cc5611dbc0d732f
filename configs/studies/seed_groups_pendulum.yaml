# Seeds trained together (docs/training.md, "Seeds trained together"): the SAC pendulum at
# the paper's budget (16,000 steps, the spinup preset, the paper's evaluation schedule),
# `baseline` evaluated with the implicit simplex, on the grid's ten seeds. Run it twice,
# into two folders, once with every seed alone and once with the ten seeds as one group:
#   rta-ablate run configs/studies/seed_groups_pendulum.yaml --seeds-per-process 1 \
#       --results results/seed_groups_pendulum_alone
#   rta-ablate run configs/studies/seed_groups_pendulum.yaml --seeds-per-process 10 \
#       --results results/seed_groups_pendulum_group
#   python scripts/compare_seed_groups.py results/seed_groups_pendulum_alone \
#       results/seed_groups_pendulum_group
name: seed_groups_pendulum
preset: spinup
rta_profile: paper
task_variant: act3
seeds: [1630, 2241, 2320, 2990, 3281, 4930, 5640, 8005, 9348, 9462]
blocks:
  - env: pendulum
    algo: sac
    rta: implicit_simplex
    config: baseline

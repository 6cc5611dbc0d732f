# Seeds trained together (docs/training.md, "Seeds trained together"): SAC Docking2D at a
# short budget (60,000 steps of the paper's 1,000,000; the spinup preset; periodic
# evaluation every 5,000 steps), `baseline` evaluated with the explicit simplex, on the grid's
# ten seeds and ten more (101-110), alone and in groups of ten:
#   rta-ablate run configs/studies/seed_groups_docking2d.yaml --seeds-per-process 1 \
#       --results results/seed_groups_docking2d_alone
#   rta-ablate run configs/studies/seed_groups_docking2d.yaml --seeds-per-process 10 \
#       --results results/seed_groups_docking2d_group
#   python scripts/compare_seed_groups.py results/seed_groups_docking2d_alone \
#       results/seed_groups_docking2d_group
name: seed_groups_docking2d
preset: spinup
rta_profile: paper
task_variant: act3
seeds: [1630, 2241, 2320, 2990, 3281, 4930, 5640, 8005, 9348, 9462,
        101, 102, 103, 104, 105, 106, 107, 108, 109, 110]
overrides:
  total_timesteps: 60000
  evaluation.every: 5000
blocks:
  - env: docking2d
    algo: sac
    rta: explicit_simplex
    config: baseline

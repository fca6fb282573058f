# Thesis ch. 5 (section 5.5): ten robots, persistent informative controller for multiple
# robots (figs. 5-1 .. 5-7). SPEC.md §9, row "ch5 multi PIC". Each robot zig-zags over its
# own part of the square (a 5 x 2 split), so that together they sweep most of it
# (fig. 5-4). D_max "very large": zeta * l_rr' = 10. The thesis gives neither the
# consumption rate nor the speed limits: c = 60 and speeds in [0.4, 4] m/s are our choice.
name: ch5_multi_pic
description: Ten robots, 24 waypoints each, persistent informative controller (thesis 5.5)
dt: 0.01
seed: 0
environment:
  basis: {grid: [5, 5], sigma: 0.4, rho_trunc: 0.2}
  weights: {7: 60, 8: 60, 9: 60, 12: 60, 13: 60, 14: 60, 17: 60, 18: 60, 19: 60}
quadrature: {resolution: 128}
controller: {K: 90, W_s: 100, W_n: 3}
adaptation: {gamma: 2000, Gamma: 1.0, w: 10, zeta: 10, l_const: 1.0}
persistent:
  rho: 0.08
  c: 60
  v_min: 0.4
  v_max: 4.0
  pois: {grid: [8, 8]}
  tau_dwell: 0.009
  profile_every: 10
# The multi-rate schedule 10:10 (docs/speed_lp.md, "the schedule as the default"): the
# waypoints move on every 10th shaping step, by 10 steps of (2.17) with the cells held
# (the partition and the margin guard run on those steps only), and the speed LP is
# solved on every 10th step. Its results lie inside the band that a nanometre of round-off
# gives the per-step schedule (bench/bench_rates.py --perturb), at a seventh of its cost.
# `--set phases.shaping_every=1 --set persistent.profile_every=1` runs the thesis's
# per-step schedule.
phases: {learning_laps: 1, shaping_steps: 400, shaping_every: 10}
robots:
  - start: 0
    path:
      zigzag: {n: 24, box: [[0.02, 0.02], [0.18, 0.48]], rows: 4, axis: y}
  - start: 0
    path:
      zigzag: {n: 24, box: [[0.22, 0.02], [0.38, 0.48]], rows: 4, axis: y}
  - start: 0
    path:
      zigzag: {n: 24, box: [[0.42, 0.02], [0.58, 0.48]], rows: 4, axis: y}
  - start: 0
    path:
      zigzag: {n: 24, box: [[0.62, 0.02], [0.78, 0.48]], rows: 4, axis: y}
  - start: 0
    path:
      zigzag: {n: 24, box: [[0.82, 0.02], [0.98, 0.48]], rows: 4, axis: y}
  - start: 0
    path:
      zigzag: {n: 24, box: [[0.02, 0.52], [0.18, 0.98]], rows: 4, axis: y}
  - start: 0
    path:
      zigzag: {n: 24, box: [[0.22, 0.52], [0.38, 0.98]], rows: 4, axis: y}
  - start: 0
    path:
      zigzag: {n: 24, box: [[0.42, 0.52], [0.58, 0.98]], rows: 4, axis: y}
  - start: 0
    path:
      zigzag: {n: 24, box: [[0.62, 0.52], [0.78, 0.98]], rows: 4, axis: y}
  - start: 0
    path:
      zigzag: {n: 24, box: [[0.82, 0.52], [0.98, 0.98]], rows: 4, axis: y}
figures:
  learning_snapshots: [1, 25]
  shaping_snapshots: [1, 20, 50, 100, 200, 400]

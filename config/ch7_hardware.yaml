# Thesis ch. 7 (section 7.3): the two-quadrotor experiment, persistent informative
# controller for multiple robots (figs. 7-2 .. 7-13). SPEC.md §9, row "ch7 hardware".
# Each robot zig-zags over one half of the square (fig. 7-3). D_max "very large":
# zeta * l_rr' = 20. The thesis gives neither the consumption rate nor the speed limits:
# c = 120 and speeds in [0.3, 3] m/s are our choice (with c = 60 the two robots cannot
# keep every point of interest bounded on any paths the controller reaches).
name: ch7_hardware
description: Two quadrotors, 44 waypoints each, persistent informative controller (thesis 7.3)
dt: 0.01
seed: 0
environment:
  basis: {grid: [5, 5], sigma: 0.4, rho_trunc: 0.2}
  weights: {3: 60, 4: 60, 5: 60, 10: 60, 15: 60, 20: 60, 23: 60, 24: 60, 25: 60}
quadrature: {resolution: 128}
controller: {K: 90, W_s: 150, W_n: 6}
adaptation: {gamma: 3000, Gamma: 1.0, w: 3, zeta: 20, l_const: 1.0}
persistent:
  rho: 0.12
  # The robots consumed with 0.126 (p. 113); the simulator consumes as the controller models
  # (rho_consume = rho): bench/thesis_ch7.py runs 0.126.
  c: 120
  v_min: 0.3
  v_max: 3.0
  pois: {grid: [10, 10]}
  tau_dwell: 0.009
  profile_every: 10
# 1,130 shaping iterations and the snapshots of fig. 7-13a-f (p. 117).
# The multi-rate schedule 5:10 (docs/speed_lp.md, "evening: ch. 7 at 5:10"): the
# waypoints move on every 5th shaping step, by 5 steps of (2.17) with the cells held
# (the partition, the margin guard and the collision filter run on those steps only), and
# the speed LP is solved on every 10th step. Its results lie inside the band that a
# nanometre of round-off gives the per-step schedule (bench/bench_rates.py --perturb), at
# a third of its cost in the simulator; in the graph, the LP every 10th step halves what
# the persistent nodes cost over 5:5. `--set phases.shaping_every=1 --set
# persistent.profile_every=1` runs the thesis's per-step schedule.
phases: {learning_laps: 1, shaping_steps: 1130, shaping_every: 5}
robots:
  - start: 0
    path:
      zigzag: {n: 44, box: [[0.05, 0.05], [0.45, 0.95]], rows: 4, axis: y}
  - start: 0
    path:
      zigzag: {n: 44, box: [[0.55, 0.05], [0.95, 0.95]], rows: 4, axis: y}
figures:
  learning_snapshots: [1, 50]
  shaping_snapshots: [1, 10, 30, 120, 210, 1130]
# Collision avoidance (thesis ch. 7 used Min-Time; SPEC §7 and core/collision/reshaping_zones.py for
# the rule that keeps it safe while the paths reshape). The thesis flies ~0.5 m quadrotors
# in a large room; scaled to this unit square we take a 0.03 m robot radius and a safety
# disk of 3 robot radii (rho_safe = 0.09 m), so the two zig-zags' inner passes (0.1 m
# apart) share zones. Guarantee: no two safety disks ever overlap (centres > 0.18 m apart).
collision:
  robot_radius: 0.03
  safety_radius: 0.09
  policy: min_time

# Thesis ch. 3 (section 3.4.2): one robot, persistent informative controller
# (figs. 3-2 .. 3-8). SPEC.md §9, row "ch3 single PIC". The thesis gives neither the
# consumption rate nor the speed limits: c = 200 and speeds in [0.4, 4] m/s are our
# choice (documented in docs/scenarios.md), picked so the true margin starts negative (most
# points of interest lie off the zig-zag's narrow footprint) and can become positive.
name: ch3_single_pic
description: Single robot, 70 waypoints, persistent informative controller (thesis section 3.4.2)
dt: 0.01
seed: 0
environment:
  basis: {grid: [5, 5], sigma: 0.18, rho_trunc: 0.1}
  weights: {6: 20, 7: 10, 8: 16, 14: 10, 17: 16}
quadrature: {resolution: 128}
controller: {K: 90, W_s: 50, W_n: 3}
adaptation: {gamma: 2000, Gamma: 1.0, w: 1}
persistent:
  rho: 0.05
  c: 200
  v_min: 0.4
  v_max: 4.0
  pois: {grid: [12, 12]}
  tau_dwell: 0.009
phases: {learning_laps: 1, shaping_steps: 375}
robots:
  - start: 0
    path:
      zigzag: {n: 70, box: [[0.05, 0.05], [0.95, 0.95]], rows: 6, axis: x}
figures:
  learning_snapshots: [1, 100]
  shaping_snapshots: [1, 25, 50, 100, 200, 375]

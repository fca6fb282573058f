# Thesis ch. 4 (section 4.5.2): ten robots, multi-robot informative path controller
# (figs. 4-2 .. 4-8). SPEC.md §9, row "ch4 multi IPC". All robots start on about the
# same zig-zag (jitter 5 mm, seeded), spread evenly along it. D_max "very large":
# zeta * l_rr' = 10 for every pair. Speed chosen so the learning lap takes ~135 steps.
name: ch4_multi_ipc
description: Ten robots, 28 waypoints each, multi-robot informative path controller (4.5.2)
dt: 0.01
seed: 0
environment:
  basis: {grid: [5, 5], sigma: 0.4, rho_trunc: 0.2}
  weights: {1: 60, 2: 60, 3: 60, 4: 60, 5: 60, 6: 60, 7: 60, 8: 60, 9: 60, 10: 60,
            11: 60, 12: 60, 13: 60, 14: 60, 15: 60, 16: 60, 17: 60, 18: 60, 19: 60, 20: 60,
            21: 60, 22: 60, 23: 60, 24: 60, 25: 60}
quadrature: {resolution: 256}
controller: {K: 90, W_s: 500, W_n: 70}
adaptation: {gamma: 2000, Gamma: 1.0, w: 10, zeta: 10, l_const: 1.0}
phases: {learning_laps: 1, shaping_steps: 1360}
robots:
  count: 10
  speed: 5.0
  jitter: 0.005
  path:
    zigzag: {n: 28, box: [[0.05, 0.05], [0.95, 0.95]], rows: 6, axis: x}
figures:
  learning_snapshots: [1, 20]
  shaping_snapshots: [1, 10, 55, 110, 220, 1360]

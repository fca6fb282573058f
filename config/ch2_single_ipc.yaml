# Thesis ch. 2 (section 2.5.2): one robot, informative path controller (figs. 2-2 .. 2-7).
# SPEC.md §9, row "ch2 single IPC". Speed chosen so the learning lap takes ~165 steps,
# as in figs. 2-2/2-3 (the thesis does not state the robot speed).
name: ch2_single_ipc
description: Single robot, 59 waypoints, informative path controller (thesis section 2.5.2)
dt: 0.01
seed: 0
environment:
  basis: {grid: [5, 5], sigma: 0.4, rho_trunc: 0.2}
  weights: {7: 80, 8: 60, 12: 70}
quadrature: {resolution: 128}
controller: {K: 50, W_s: 150, W_n: 5}
adaptation: {gamma: 2000, Gamma: 1.0, w: 30}
phases: {learning_laps: 1, shaping_steps: 1000}
robots:
  - speed: 4.2
    start: 0
    path:
      zigzag: {n: 59, box: [[0.05, 0.05], [0.95, 0.95]], rows: 6, axis: x}
figures:
  learning_snapshots: [1, 40]
  shaping_snapshots: [1, 15, 60, 200, 300, 1000]

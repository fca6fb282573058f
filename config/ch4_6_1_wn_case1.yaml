# Thesis section 4.6.1, case 1 (W_n = 30): the neighbour-distance weight decides how short
# the informative paths are (figs. 4-9 .. 4-16). SPEC.md §9, row "ch4.6.1 W_n study".
# Both cases start from practically the same paths (fig. 4-9): two zig-zags, one along
# x and one along y. zeta * l_rr' = 20.
name: ch4_6_1_wn_case1
description: Two robots, 40 waypoints each, W_n = 30 (thesis section 4.6.1, case 1)
dt: 0.01
seed: 0
environment:
  basis: {grid: [5, 5], sigma: 0.4, rho_trunc: 0.2}
  weights: {1: 80, 2: 80, 3: 80, 16: 80, 17: 80, 18: 80}
quadrature: {resolution: 128}
controller: {K: 90, W_s: 150, W_n: 30}
adaptation: {gamma: 2000, Gamma: 1.0, w: 30, zeta: 20, l_const: 1.0}
phases: {learning_laps: 1, shaping_steps: 800}
robots:
  - speed: 4.0
    start: 0
    path:
      zigzag: {n: 40, box: [[0.05, 0.05], [0.95, 0.95]], rows: 6, axis: x}
  - speed: 4.0
    start: 0
    path:
      zigzag: {n: 40, box: [[0.05, 0.05], [0.95, 0.95]], rows: 6, axis: y}
figures:
  learning_snapshots: [1]
  shaping_snapshots: [1, 50, 200, 800]

# Thesis section 4.6.2, case 1: the initial paths decide which local minimum the team
# reaches (figs. 4-17 .. 4-24). SPEC.md §9, row "ch4.6.2 initial paths". The thesis's
# figure of the initial paths is not legible in the OCR; case 1 splits the square into
# a left and a right half, one zig-zag each. zeta * l_rr' = 20.
name: ch4_6_2_initial_case1
description: Two robots, each sweeping one half (left/right) of the square (section 4.6.2, case 1)
dt: 0.01
seed: 0
environment:
  basis: {grid: [5, 5], sigma: 0.18, rho_trunc: 0.15}
  weights: {7: 25, 9: 25, 11: 25, 15: 25, 16: 25, 20: 25}
quadrature: {resolution: 128}
controller: {K: 90, W_s: 50, W_n: 3}
adaptation: {gamma: 500, Gamma: 1.0, w: 3, zeta: 20, l_const: 1.0}
phases: {learning_laps: 1, shaping_steps: 800}
robots:
  - speed: 3.0
    start: 0
    path:
      zigzag: {n: 40, box: [[0.05, 0.05], [0.48, 0.95]], rows: 6, axis: y}
  - speed: 3.0
    start: 0
    path:
      zigzag: {n: 40, box: [[0.52, 0.05], [0.95, 0.95]], rows: 6, axis: y}
figures:
  learning_snapshots: [1]
  shaping_snapshots: [1, 50, 200, 800]

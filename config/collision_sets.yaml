# Trajectory sets of the collision-avoidance study (thesis §6.6, fig. 6-5).
#
# Six sets of 2-4 robots on closed paths that cross: circles, ellipses and
# figure-eights in the unit square [m, ENU]. The OCR copy of the thesis has no
# coordinates for fig. 6-5, so these are our own sets in its spirit.
#
# Each robot is a named shape sampled at `waypoints` points (evenly in the curve
# parameter, waypoint 0 at `phase` of the parameter, counter-clockwise unless
# `clockwise: true`); see infopath_ros.core.collision.study.shape_waypoints:
#   circle:  center [x, y], radius r            -> c + r (cos t, sin t)
#   ellipse: center, axes [a, b], angle_deg g   -> c + R(g) (a cos t, b sin t)
#   figure8: center, size [a, b], angle_deg g   -> c + R(g) (a sin t, b sin t cos t)
#            (lemniscate of Gerono; it crosses itself at its centre)
#   or an explicit closed list `waypoints: [[x, y], ..., first again]`.
#
# Physical parameters (`defaults`, overridable per set):
#   robot_radius [m]; safety_factor: safety disk = 1.25 robot radii (thesis);
#   v_min, v_max [m/s] speed limits of the speed-profile LP; dt [s] step
#   (v_max*dt must not exceed the safety radius); footprint_radius [m] sensor
#   footprint; consumption [units/s] c of every robot; phi_range [units/s]
#   production rates are drawn uniformly from it (seeded by the study's --seed);
#   n_pois POIs per case (10 in the thesis).
defaults:
  waypoints: 60
  robot_radius: 0.02
  safety_factor: 1.25
  v_min: 0.05
  v_max: 0.5
  dt: 0.01
  footprint_radius: 0.08
  consumption: 12.0
  phi_range: [0.5, 1.5]
  n_pois: 10
sets:
  - name: set1
    robots:
      - {shape: circle, center: [0.38, 0.5], radius: 0.22}
      - {shape: circle, center: [0.62, 0.5], radius: 0.22, clockwise: true}
  - name: set2
    robots:
      - {shape: circle, center: [0.5, 0.5], radius: 0.25}
      - {shape: ellipse, center: [0.5, 0.5], axes: [0.42, 0.14]}
  - name: set3
    robots:
      - {shape: figure8, center: [0.5, 0.5], size: [0.4, 0.3]}
      - {shape: circle, center: [0.3, 0.28], radius: 0.15}
      - {shape: circle, center: [0.7, 0.72], radius: 0.15, clockwise: true}
  - name: set4
    robots:
      - {shape: circle, center: [0.38, 0.4], radius: 0.2}
      - {shape: circle, center: [0.62, 0.4], radius: 0.2}
      - {shape: circle, center: [0.5, 0.61], radius: 0.2}
  - name: set5
    robots:
      - {shape: circle, center: [0.36, 0.36], radius: 0.2}
      - {shape: circle, center: [0.64, 0.36], radius: 0.2, clockwise: true}
      - {shape: circle, center: [0.36, 0.64], radius: 0.2, clockwise: true}
      - {shape: circle, center: [0.64, 0.64], radius: 0.2}
  - name: set6
    robots:
      - {shape: ellipse, center: [0.5, 0.5], axes: [0.42, 0.14]}
      - {shape: ellipse, center: [0.5, 0.5], axes: [0.14, 0.42]}
      - {shape: figure8, center: [0.5, 0.5], size: [0.3, 0.3], angle_deg: 45}
      - {shape: circle, center: [0.5, 0.5], radius: 0.3}

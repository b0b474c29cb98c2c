name: crawler
paper: Fig. 4a-d (crawling in a brace)
description: >
  Six vertices with Agilus 30 (3 mm) hinges, affixed at vertices 1, 2 and 5, 6 (our 0, 1 and 4, 5)
  to a free-standing rigid brace that keeps the chain buckled (Methods "Crawling experiments":
  dl/l0 ~ 0.1, i.e. strain dl/(3 l0) = 0.0333 over the three arms between the braces). The brace
  translates and carries its own weight; the chain lies on a substrate (the line y = 0) under the
  effective gravity of a table tilted by 0.6 deg (g_eff = 0.1 m/s^2), buckled toward it so that the
  two free vertices touch it in turn. Inertial, m = 0.2 kg per vertex; foot friction mu = 0.5 (the
  paper gives no value). ko = 12 mN m/rad (the paper sweeps ko, Fig. 4c). The analysis reports the
  crawling velocity, the gait (crawling, or bouncing when no vertex touches the ground more than
  half of the time) and the direction of the shape wave.
parameters:
  n_vertices: 6
  material: agilus-3mm        # B = 3.90 mN m/rad, Gamma = 7.38 mN m s/rad
  arm_length: 0.075
  mass: 0.2
  left_end: clamped
  right_end: clamped
  brace: true
  strain: 0.0333              # dl = 0.1 l0
  buckle_sign: -1.0           # buckled toward the ground
  origin: [0.0, 0.03]         # vertex 0 [m], above the ground line
  ground: true
  ground_y: 0.0
  gravity: 0.1                # g_eff [m/s^2], toward -y
  friction_coefficient: 0.5
  ko: 0.012
  tau_max: 0.012
  control_period: 0.01
  rtol: 1.0e-5
  initial_kick: 1.0e-3
  duration: 30.0
  analysis: locomotion

name: buckled-chain
paper: Fig. 1 (buckled 12-vertex chain)
description: >
  Twelve vertices with Agilus 30 (6 mm) hinges; the two extremal vertices at each end are clamped
  (clamped-tangent boundary condition), vertices 1 and 12 carry no hinge and their motors are off,
  tau_2 = ko dtheta_3 and tau_11 = -ko dtheta_10 (paper Methods "Buckled chain"). Compressed at
  strain dl/(9 l0) = 0.05 (the paper does not give dl; our choice). Inertial, m = 0.2 kg.
parameters:
  n_vertices: 12
  material: agilus-6mm        # B = 8.78 mN m/rad, Gamma = 22.04 mN m s/rad
  arm_length: 0.075
  mass: 0.2
  left_end: clamped
  right_end: clamped
  clamp_anchor: false
  strain: 0.05
  ko: 0.010                   # [N m/rad]
  tau_max: 0.012
  control_period: 0.01
  rtol: 1.0e-5
  initial_kick: 1.0e-3
  duration: 30.0
  analysis: generic

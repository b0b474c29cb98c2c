name: truss
paper: Fig. 3 (odd von Mises truss)
description: >
  Four motorised vertices (L, LC, RC, R) with silicone hinges, both ends clamped (the end vertices'
  angles are measured against the clamp bar), buckled at strain dl/(3 l0) = 0.04. Static and
  polarised below ko_c, self-snapping above (theory ko_c/B = 1/(2 sqrt 5) = 0.224 at the critical
  exceptional point). Overdamped (mass 0): the paper's theory neglects inertia and substrate
  friction; the stiff, damped arms relax quasi-statically.
parameters:
  n_vertices: 4
  material: silicone          # B = 20 mN m/rad, Gamma = 0.4 mN m s/rad
  arm_length: 0.075           # [m]
  mass: 0.0                   # overdamped
  substrate_friction: 0.0     # the paper's truss theory: beta = 0 (the arms are damped springs)
  left_end: clamped
  right_end: clamped
  clamp_anchor: true
  strain: 0.04
  ko: 6.0e-3                  # [N m/rad], ko/B = 0.3 (above threshold)
  tau_max: 0.012              # [N m]
  control_period: 0.01        # [s], 100 Hz encoders
  rtol: 1.0e-4
  initial_kick: 1.0e-4        # [m] breaks the symmetry at t = 0
  duration: 20.0              # [s]
  analysis: truss

name: wave
paper: Fig. 2 (one-way flexural waves in an unbuckled chain)
description: >
  Twenty-two vertices with Agilus 30 (6 mm) hinges, not under compression or tension; the paper
  confines the ends loosely with masking tape, we leave them free (pinning them to an exactly
  straight span would leave no slack for a transverse kick). Inertial, m = 0.2 kg per vertex, no
  substrate friction. ko = 34 mN m/rad (paper Methods "Unbuckled chain"). The middle vertex is
  displaced by initial_kick at t = 0 (--set kick_vertex=1 kicks next to the left edge); the
  analysis reports where the bending travels: wave_direction +1 toward vertex 21, -1 toward vertex 0.
parameters:
  n_vertices: 22
  material: agilus-6mm        # B = 8.78 mN m/rad, Gamma = 22.04 mN m s/rad
  arm_length: 0.075
  mass: 0.2
  left_end: free
  right_end: free
  ko: 0.034                   # [N m/rad]
  tau_max: 0.012
  control_period: 0.01
  rtol: 1.0e-5
  initial_kick: 5.0e-3        # [m]
  duration: 3.0
  analysis: wave

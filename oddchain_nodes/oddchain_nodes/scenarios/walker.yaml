name: walker
paper: Fig. 4g-h (walking by a tilted standing chain)
description: >
  Six vertices with Agilus 30 (3 mm) hinges standing on the ground: the top end is clamped to a rail
  that slides sideways (along x) and the foot is free (Methods "Walking experiments"). The chain is
  lowered onto the ground over ground_ramp seconds until its foot is pushed in by dl/5l0 = 0.23; it
  is tilted by `tilt` (phi [rad], counter-clockwise: phi > 0 puts the foot to +x of the clamp, the
  chain leans toward -x). Effective gravity of a table tilted by 2.8 deg, g_eff = 0.5 m/s^2, pushes
  the foot on the ground. The clamp bar acts as an anchor: the top vertex's hinge is measured against
  it. Not from the paper: foot friction mu = 1.0 (silicone rubber foot), a stick velocity of 1e-4 m/s
  and ko = 30 mN m/rad: with our model the chain at the paper's 8.46 mN m/rad settles into a static
  lean on the free rail. The paper's gait (no net motion at phi = 0, faster with phi) appears only
  in a narrow window, ko ~ 19 mN m/rad with mu ~ 0.15 (see README, Known gaps). Inertial, m = 0.2 kg.
parameters:
  n_vertices: 6
  material: agilus-3mm
  arm_length: 0.075
  mass: 0.2
  left_end: clamped
  right_end: free
  clamp_anchor: true
  slide_end: left
  slide_direction: [1.0, 0.0]
  chain_direction: [0.0, -1.0]  # from the top clamp down to the foot
  tilt: 0.1                   # phi [rad]
  origin: [0.0, 0.5]
  ground: true
  ground_strain: 0.23         # dl / 5 l0
  ground_ramp: 2.0            # [s]
  gravity: 0.5
  friction_coefficient: 1.0
  stick_velocity: 1.0e-4      # [m/s]: a true stick; at the default 1e-3 the foot creeps at walking speeds
  ko: 0.030
  tau_max: 0.012
  control_period: 0.01
  rtol: 1.0e-5
  initial_kick: 1.0e-3
  duration: 40.0
  analysis: locomotion

name: follower
paper: SI Sec. 5 (buckled chain driven by follower forces)
description: >
  The four-node truss with its end nodes pinned (SI Sec. 5: nodes 1 and 4), buckled at strain 0.04,
  without odd torques (ko = 0): every node but the first is pushed by a follower force of magnitude
  follower_force [N] along its bond toward the previous node, with substrate drag (Rayleigh function
  eq. Rayleigh, eta = substrate_friction). Overdamped. Local transport is enough (no motors act);
  the follower force needs the numpy engine (it is not in the compiled kernels). The analysis is the
  truss's (theta_S of the two hinges, snapping or static).
parameters:
  n_vertices: 4
  material: silicone
  arm_length: 0.075
  mass: 0.0
  substrate_friction: 0.07    # eta [N s/m] ~ Gamma / l0^2
  left_end: pinned
  right_end: pinned
  strain: 0.04
  ko: 0.0
  follower_force: 0.2         # [N]
  rtol: 1.0e-5
  initial_kick: 1.0e-4
  duration: 20.0
  analysis: truss

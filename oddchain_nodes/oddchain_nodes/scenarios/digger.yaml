name: digger
paper: Fig. 4f (digging into a granular pile)
description: >
  Six vertices with Agilus 30 (3 mm) hinges standing with the top end clamped (two vertices, as in
  the buckling experiments) and the foot free, just above a bed of 400 beads (1.5 g, radius 4 mm) in
  a box 30 cm wide, open at the top, under g_eff = 0.5 m/s^2. The clamp is driven down by 10 cm over
  20 s (the paper compresses by hand, step by step), which pushes the foot through the beads to the
  bottom; ko = 42.3 mN m/rad saturates the motors (Methods "Digging experiments"). The analysis
  reports the hole: its width (widest bead-free gap at four heights in the bed), the beads displaced,
  and the shape wave's direction (+1: toward the foot). Bead contact stiffness, drag and the arms'
  thickness are our choices; beads have no tangential friction. In this 7.7 cm bed the two signs of
  ko dig holes of the same width; in shallower or lighter beds ko > 0 (waves that start in the bed)
  digs the wider one, the paper's sense (README, Known gaps; the report's digger_depth.png).
parameters:
  n_vertices: 6
  material: agilus-3mm
  arm_length: 0.075
  mass: 0.2
  left_end: clamped
  right_end: free
  chain_direction: [0.0, -1.0]
  origin: [0.0, 0.46]         # the foot starts at 8.5 cm, just above the settled bed (7.7 cm)
  ground: true
  ground_y: 0.0
  gravity: 0.5
  bed_beads: 400
  bed_width: 0.30
  bead_radius: 0.004
  bead_mass: 0.0015
  lower_by: 0.10
  lower_time: 20.0
  ko: 0.0423
  tau_max: 0.012
  control_period: 0.01
  rtol: 1.0e-5
  initial_kick: 1.0e-3
  duration: 40.0
  analysis: digger

name: crawler-kicks
paper: Methods Fig. S-Robustness (a), Supplementary Video 5
description: >
  The crawler scenario, kicked by hand three times from different directions (a free vertex is
  displaced by 4 cm, the rigid arms follow). The analysis compares the limit cycle's amplitude (RMS
  of the hinge angles about their mean, over recovery_window seconds) just before each kick with the amplitude at the
  end of its recovery, just before the next kick: recovered when within 5 %.
parameters:
  n_vertices: 6
  material: agilus-3mm
  arm_length: 0.075
  mass: 0.2
  left_end: clamped
  right_end: clamped
  brace: true
  strain: 0.0333
  buckle_sign: -1.0
  origin: [0.0, 0.03]
  ground: true
  ground_y: 0.0
  gravity: 0.1
  friction_coefficient: 0.5
  ko: 0.012
  tau_max: 0.012
  control_period: 0.01
  rtol: 1.0e-5
  initial_kick: 1.0e-3
  duration: 60.0
  analysis: kick_recovery
  recovery_window: 6.0
schedule:
  - {t: 20.0, kick: {vertex: 2, mode: displacement, dx: 0.0, dy: 0.04}}
  - {t: 33.0, kick: {vertex: 3, mode: displacement, dx: -0.04, dy: 0.0}}
  - {t: 46.0, kick: {vertex: 2, mode: displacement, dx: 0.03, dy: 0.03}}

name: response-time
paper: Methods Fig. ResponseTime (2-unit impulse test, hardware bound 50 ms)
description: >
  Two motorised units (vertices 1 and 2 of a free four-vertex chain; the end vertices carry no hinge)
  at rest. At t = 0.5 s vertex 1 is deflected by 5 mm; the analysis reports when vertex 2's motor
  command reacts: the deflection is read by the encoder, shared with the neighbour, turned into a
  torque and delivered to the motor (sense -> communicate -> actuate). Meant for the realtime clock
  over DDS (`./oddchain run response-time --clock realtime`), where the answer includes the real
  message latency; in lockstep the torque reacts in the kick's own tick by construction. Resolution:
  one control period (10 ms). Inertial, Agilus 30 (6 mm) hinges, ko = 20 mN m/rad.
parameters:
  n_vertices: 4
  material: agilus-6mm
  arm_length: 0.075
  mass: 0.2
  left_end: free
  right_end: free
  ko: 0.020
  tau_max: 0.012
  control_period: 0.01
  rtol: 1.0e-5
  duration: 1.5
  analysis: response_time
schedule:
  - {t: 0.5, kick: {vertex: 1, mode: displacement, dx: 0.0, dy: 0.005}}

# Ground-truth state of the whole chain (bridge -> everyone). Arrays are indexed by vertex.
builtin_interfaces/Time stamp   # sim time of this state
float64 sim_time                # simulated time since start [s]
uint64 tick                     # control ticks completed
float64[] x                     # vertex positions, x [m] (table frame)
float64[] y                     # vertex positions, y [m]
float64[] vx                    # vertex velocities [m/s]
float64[] vy                    # vertex velocities [m/s]
float64[] angles                # hinge angles theta [rad], flat = pi (end vertices: pi)
float64[] torques               # motor torques applied during the last tick [N m]

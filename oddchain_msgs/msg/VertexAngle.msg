# The angle a vertex shares with its two neighbours (vertex -> vertex i-1, i+1).
builtin_interfaces/Time stamp   # stamp of the encoder reading this angle comes from
uint64 tick                     # control tick of that reading
uint16 vertex                   # index of the vertex that publishes
float64 angle                   # hinge angle theta [rad], flat = pi
float64 deviation               # dtheta = theta - theta0 [rad], what the neighbours' torque law uses

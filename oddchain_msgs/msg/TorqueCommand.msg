# A motor torque command (vertex -> bridge). Sign convention: the torque adds to the hinge's
# angular tension tau = B dtheta + Gamma dtheta_dot + torque (paper SI eq. "tau").
builtin_interfaces/Time stamp   # stamp of the (latest) angles the torque was computed from
uint64 tick                     # control tick those angles belong to
uint16 vertex                   # index of the commanding vertex
float64 torque                  # motor torque [N m], already clipped to +-tau_max by the vertex
bool saturated                  # true when the unclipped torque exceeded tau_max

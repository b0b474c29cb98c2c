# One hinge-angle reading of one vertex, as its absolute encoder delivers it (bridge -> vertex).
builtin_interfaces/Time stamp   # time the angle was sampled (sim time in lockstep, wall time in realtime)
uint64 tick                     # control tick the reading belongs to (bridge tick counter)
uint16 vertex                   # vertex index along the chain, 0-based
float64 angle                   # hinge angle theta [rad], counter-clockwise, flat chain = pi, quantised as the encoder is
int32 raw_counts                # the encoder's raw reading [counts], angle = raw_counts * 2 pi / counts_per_rev

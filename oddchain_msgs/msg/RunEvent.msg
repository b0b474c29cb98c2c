# A change made to a running emulation from outside (oddchain kick, oddchain param set /chain/bridge),
# as the bridge applied it (bridge -> /chain/events, recorded). It has the form of a scenario's
# schedule event, so that a recording's analysis adds it to the recorded schedule.
float64 t                       # simulated time it took effect [s]: the start of tick `tick`
uint64 tick                     # the control tick it took effect at
string kind                     # 'kick' or 'set'
string args_json                # its arguments as JSON, SI units: kick {"vertex", "mode", "dx", "dy"}
                                # ([m] displacement or [N s] impulse); set {"ko" [N m/rad], "tau_max"
                                # [N m], "digital_stiffness" [N m/rad], "strain" [-]}

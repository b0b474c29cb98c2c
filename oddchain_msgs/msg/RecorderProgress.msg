# How far a recorder has got (recorder -> /oddchain/recorder_progress, about 50 times a second), and
# that it stops (once, on /oddchain/recorder_leaving: the bridge no longer waits for it). A lockstep
# bridge keeps within RECORDER_LAG_TICKS ticks of every recorder that says so: the run's own
# (run --record) and one that joined it (oddchain record).
string recorder                 # the recorder node's fully qualified name: one entry per recorder
int64 tick                      # the bridge tick of the last /chain/state the recorder has taken
string host                     # where it runs (its host name) and its process id: a bridge on the same
int32 pid                       # host that waits for it checks that it is still there (a SIGKILL says nothing)

# How far a recorder has got (recorder -> /oddchain/recorder_progress, about 50 times a second, and
# once more as it stops). A lockstep bridge keeps within RECORDER_LAG_TICKS ticks of every recorder
# that says so: the run's own (run --record) and one that joined it (oddchain record).
string recorder                 # the recorder node's fully qualified name: one entry per recorder
int64 tick                      # the bridge tick of the last /chain/state the recorder has taken
bool leaving                    # true: the recorder stops; the bridge no longer waits for it
string host                     # where it runs (its host name) and its process id: a bridge on the same
int32 pid                       # host that waits for it checks that it is still there (a SIGKILL says nothing)

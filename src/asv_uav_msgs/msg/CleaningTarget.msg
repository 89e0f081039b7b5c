# One floater in a cleaning plan, in the order the boat will collect it.
uint8 STATUS_PLANNED = 0
uint8 STATUS_SKIPPED = 1           # unreachable or no intercept; see reason

uint32 track_id                    # FloaterTrack.id
uint8 status
geometry_msgs/Point intercept      # predicted intercept point, map ENU [m]; z = 0
builtin_interfaces/Time eta        # predicted intercept time [sim time]
builtin_interfaces/Time not_before # the boat should not be at the intercept before this: the meeting waits
                                   # (a moving obstacle takes the place, the floater is still in a reef's
                                   # clearance) [sim time]; zero = any time
float64 intercept_std_m            # predicted position 1-sigma at the intercept (largest axis) [m]
string reason                      # why the target was skipped (empty when planned)

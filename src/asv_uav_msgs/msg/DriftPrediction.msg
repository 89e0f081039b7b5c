# Predicted drift of one tracked floater over the prediction horizon.
uint32 track_id                    # FloaterTrack.id
PredictedPoint[] points            # ordered by stamp; points[0] is the track's current estimate

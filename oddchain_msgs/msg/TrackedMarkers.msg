# Marker positions recovered from one camera image (tracker -> everyone).
builtin_interfaces/Time stamp   # stamp of the image the markers were found in
uint64 frame                    # camera frame counter
uint16[] ids                    # marker identities, stable across frames
float64[] x                     # marker positions x [m] (table frame, through the camera calibration)
float64[] y                     # marker positions y [m]
float64[] x_px                  # marker centroid, image column [px]
float64[] y_px                  # marker centroid, image row [px]
bool[] valid                    # false where the marker was not found in this frame (x, y then meaningless)
float64[] angles                # hinge angles theta [rad] from the tracked positions (flat = pi); pi at the two ends, NaN where a neighbour is invalid

# The central crop row of one camera frame, or that no row was found in it (croprow_perception publishes
# it on /croprow/line). Signs follow REP-103 as croprow_msgs_py/line.py defines them: the robot should turn
# left (angular z > 0) when the row lies left of it or turns away to the left.
# NaN marks a value that was not measured.

# stamp and frame_id of the source camera image
std_msgs/Header header

# the source image
uint32 image_width_px
uint32 image_height_px

# the row in image pixels (x right, y down)
bool detected            # false: no row in this frame (x_top_px, x_bottom_px NaN, confidence 0)
float64 confidence       # 0..1
float64 x_top_px         # the row's x at the top edge of the image (y = 0)
float64 x_bottom_px      # the row's x at the bottom edge of the image (y = image_height_px - 1)
bool anchor_fallback     # the bottom point was not found in this frame and was carried over
float64 latency_ms       # from the image's arrival to this message

# the row as a curve on the ground, in base_link
croprow_interfaces/RowCurve curve

# where the row's plants end
croprow_interfaces/RowEnd row_end

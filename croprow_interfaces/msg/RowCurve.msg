# The crop row fitted as a curve on the ground, in base_link (x forward, y left): an arc through the
# row's point nearest the robot centre. Only meaningful when fitted is true (then every float is finite
# except row_spacing_m, which is NaN where the neighbouring rows were not measured).

bool fitted
float64 offset_m         # the row's distance from the robot centre, > 0 when the row is left of it
float64 heading_rad      # the row's tangent against the robot's heading, > 0 when it turns left of it
float64 curvature_1pm    # 1/m, > 0 when the row bends left
float64 confidence       # 0..1
float64 near_m           # the ground range (m ahead of base_link) the curve was fitted over
float64 far_m
float64 row_spacing_m    # distance to the neighbouring rows; NaN: not measured

# samples of the curve in the image, near to far (for overlays and viewers); equal lengths. float32: exact to
# 0.001 px in a 4K frame, and an empty sequence of 4-byte values is laid out alike by every CDR implementation
# (Fast-CDR pads an empty float64 sequence to 8 bytes, which rosbags' reader rejects)
float32[] image_u_px
float32[] image_v_px

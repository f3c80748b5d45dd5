# The end of the row's plants as perception sees it (only with a fitted curve).

bool seen                # false: the end is not in sight (distance_m NaN, confidence 0)
float64 distance_m       # m ahead of base_link along the row
float64 confidence       # 0..1

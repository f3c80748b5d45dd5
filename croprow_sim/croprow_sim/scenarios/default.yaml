# The paper's visual-servoing field (de Silva et al. 2023, Table 4): even ground, straight rows.
name: default
field:
  row_spacing: 0.60      # m
  plant_spacing: 0.16    # m (seed spacing)
  plant_jitter: 0.015    # m
  plant_height: 0.06     # m, ± plant_height_spread
  plant_height_spread: 0.03
  row_length: 6.0        # m
  row_count: 20
  curvature: 0.0
  gap_probability: 0.0
  weed_density: 0.0
  light_intensity: 0.8
  shadows: true
  ground_roughness: 0.0
  seed: 1
camera:
  width: 640
  height: 360
  mount_height: 0.9
  pitch_deg: -25.0
  rate: 30.0

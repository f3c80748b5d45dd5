# A harder field: curved rows, missing-plant gaps, weeds between the rows, bumpy ground, low sun.
name: hard
field:
  row_spacing: 0.60
  plant_spacing: 0.16
  plant_jitter: 0.025
  plant_height: 0.07
  plant_height_spread: 0.04
  row_length: 6.0
  row_count: 20
  curvature: 0.02          # 1/m: 0.36 m sideways over 6 m
  gap_probability: 0.04    # gaps start at 4 % of seeds
  gap_length: 0.6          # m mean gap
  weed_density: 6.0        # weeds per m²
  soil_color: [0.36, 0.31, 0.27]
  soil_roughness: 0.8
  light_direction: [0.8, 0.5, -0.45]
  light_intensity: 0.9
  shadows: true
  ground_roughness: 1.5    # deg pitch/roll
  seed: 7
camera:
  width: 640
  height: 360
  mount_height: 0.9
  pitch_deg: -25.0
  rate: 30.0

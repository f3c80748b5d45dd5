# croprow experiment endurance --fields hard: the edge of what croprow handles — sharper curves, young
# and sparse crops, long gaps, many weeds and headland grass, low sun, rough ground, a camera mount off
# its nominal pose by more than a careful fitter leaves it. Rules of the draws: default.yaml.
name: hard
base: field
rows_per_field: [2, 4]
field:
  row_spacing: [0.50, 0.75]
  curvature: [-0.05, 0.05]
  plant_height: [0.03, 0.12]
  plant_height_spread: [0.01, 0.025]
  leaf_length: [0.05, 0.12]
  plant_jitter: [0.015, 0.035]
  gap_probability: [0.0, 0.08]
  gap_length: [0.3, 1.0]
  weed_density: [0.0, 12.0]
  headland_weeds: [0.0, 6.0]
  soil_color: [[0.30, 0.26, 0.22], [0.48, 0.42, 0.36]]
  soil_roughness: [0.3, 0.9]
  light_intensity: [0.45, 1.0]
  light_direction: [[-0.9, -0.9, -0.6], [0.9, 0.9, -0.3]]
  shadows: true
  ground_roughness: [0.0, 2.0]
  row_length: [5.0, 12.0]
  headland_width: 3.0
camera:
  mount_height: [0.85, 0.95]
  pitch_deg: [-28.0, -22.0]
  roll_deg: [-1.5, 1.5]

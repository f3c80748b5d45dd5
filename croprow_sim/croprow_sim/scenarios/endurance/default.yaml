# croprow experiment endurance --fields default: the conditions croprow claims to handle.
# Each field starts from the base scenario; every key below is drawn per field: a scalar is fixed,
# [lo, hi] is uniform between them (integers when both are), [[lo…], [hi…]] uniform per element,
# {choice: [a, b]} one of them. Sections and keys are the scenario's (croprow sim check field).
name: default
base: field                   # croprow_sim/scenarios/field.yaml: rows that end, headlands at both ends
rows_per_field: [2, 4]        # serpentine: rows driven per field (one headland turn between each)
field:
  row_spacing: [0.55, 0.70]   # m (the Husky's 0.555 m track straddles one row)
  curvature: [-0.03, 0.03]    # 1/m: up to 0.54 m sideways over 6 m
  plant_height: [0.04, 0.10]  # m: growth stage
  plant_height_spread: [0.01, 0.03]
  leaf_length: [0.07, 0.11]   # m
  plant_jitter: [0.01, 0.025]
  gap_probability: [0.0, 0.03]
  gap_length: [0.3, 0.6]
  weed_density: [0.0, 4.0]    # weeds per m² between the rows
  headland_weeds: [0.0, 2.0]  # grass tufts per m² in the headlands
  light_intensity: [0.6, 0.9]
  light_direction: [[-0.5, -0.5, -1.0], [0.5, 0.5, -0.6]]
  shadows: true
  ground_roughness: [0.0, 1.0]  # deg pitch/roll of the ground (no slopes in the simulator)
  row_length: [5.0, 10.0]     # m of sown row
  headland_width: 3.0
camera:
  mount_height: [0.88, 0.92]  # m: the nominal 0.90 within the mount's tolerance (perception assumes 0.90)
  pitch_deg: [-26.0, -24.0]   # nominal −25°
  roll_deg: [-0.5, 0.5]

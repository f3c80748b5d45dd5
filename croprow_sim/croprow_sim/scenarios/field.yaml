# A field to drive whole: rows that end after 5 m, a 3 m headland at each end, several rows.
name: field
field:
  row_spacing: 0.60
  plant_spacing: 0.16
  plant_jitter: 0.015
  plant_height: 0.06
  plant_height_spread: 0.03
  row_length: 5.0          # m of sown row
  row_extension: 0.0       # the rows end: a headland lies beyond
  headland_width: 3.0      # m, at both ends
  headland_weeds: 1.0      # grass tufts per m² in the headlands
  row_count: 9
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

# The campus loop at dusk: the sun 6 deg above the horizon, orange and weak, a dim sky; long shadows
# of the trees, low contrast and more noise after the auto exposure raises the gain.
name: dusk
description: campus loop at dusk, sun 6 deg high and orange, dim sky, long tree shadows
road:
  start_x_m: -40.0
  start_y_m: -10.0
  start_heading_deg: 0.0
  width_m: 5.5
  closed: true
  surface: asphalt
  verge_left: grass_dry
  verge_right: grass_dry
  traffic: right
  segments:
    - {straight_m: 80.0}
    - {radius_m: 15.0, angle_deg: 90.0}
    - {straight_m: 40.0}
    - {radius_m: 15.0, angle_deg: 90.0}
    - {straight_m: 20.0}
    - {radius_m: 20.0, angle_deg: -90.0}
    - {straight_m: 15.0}
    - {radius_m: 20.0, angle_deg: 90.0}
    - {straight_m: 20.0}
    - {radius_m: 15.0, angle_deg: 90.0}
    - {straight_m: 95.0}
    - {radius_m: 15.0, angle_deg: 90.0}
sun: {azimuth_deg: 60.0, elevation_deg: 6.0, irradiance: 0.35, colour: [1.0, 0.6, 0.3]}
sky: {irradiance: 0.08, colour: [0.5, 0.55, 0.9], zenith_colour: [0.15, 0.2, 0.45], horizon_colour: [0.9, 0.55, 0.35]}
tree_rows:
  - {s_from_m: 20.0, s_to_m: 70.0, spacing_m: 12.0, lateral_m: 7.0}
  - {s_from_m: 250.0, s_to_m: 330.0, spacing_m: 12.0, lateral_m: -7.0}
obstacles:
  - {kind: building, at: {s_m: 140.0, lateral_m: 18.0}, length_m: 30.0, width_m: 12.0, height_m: 8.0}
start: {s_m: 2.0}
texture_seed: 15

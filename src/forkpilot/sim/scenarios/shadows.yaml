# The campus loop under a low afternoon sun with rows of trees on both sides and buildings that throw
# long shadows across the road, and clouds that dim the sun from time to time: the case the paper's
# pre-processing P = B/255 + B/(R+G+B) is for.
name: shadows
description: campus loop, low sun, tree rows and buildings casting long shadows across the road, passing clouds
road:
  start_x_m: -40.0
  start_y_m: -10.0
  start_heading_deg: 0.0
  width_m: 5.5
  closed: true
  surface: asphalt
  verge_left: grass
  verge_right: grass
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
sun: {azimuth_deg: 100.0, elevation_deg: 30.0, irradiance: 1.0}
sky: {irradiance: 0.25}
clouds: {cover: 0.5, period_s: 40.0, seed: 3}
tree_rows:
  - {s_from_m: 8.0, s_to_m: 78.0, spacing_m: 9.0, lateral_m: 5.5, canopy_radius_m: 3.0, canopy_height_m: 6.0}
  - {s_from_m: 12.0, s_to_m: 78.0, spacing_m: 11.0, lateral_m: -5.0, canopy_radius_m: 2.5, canopy_height_m: 5.0}
  - {s_from_m: 120.0, s_to_m: 160.0, spacing_m: 8.0, lateral_m: 5.0}
  - {s_from_m: 270.0, s_to_m: 400.0, spacing_m: 10.0, lateral_m: -5.0, canopy_radius_m: 3.0, canopy_height_m: 6.0}
obstacles:
  - {kind: building, at: {s_m: 100.0, lateral_m: 14.0}, length_m: 20.0, width_m: 12.0, height_m: 12.0}
  - {kind: building, at: {s_m: 215.0, lateral_m: -14.0}, length_m: 20.0, width_m: 10.0, height_m: 9.0}
  - {kind: wall, at: {s_m: 340.0, lateral_m: 5.0}, length_m: 30.0, width_m: 0.3, height_m: 3.0}
patches:
  - {material: asphalt_worn, s_m: 40.0, lateral_m: -1.2, length_m: 8.0, width_m: 2.0}
  - {material: asphalt_dark, s_m: 190.0, lateral_m: 0.0, length_m: 12.0, width_m: 5.5}
start: {s_m: 2.0}
texture_seed: 12

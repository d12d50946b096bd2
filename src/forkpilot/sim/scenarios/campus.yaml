# A campus loop like the paper's Figure 7: 427 m of straights with left bends and an S-bend (a right
# bend followed by a left one), 5.5 m wide asphalt without painted lines, grass verges, a few trees
# and buildings. The truck drives the right lane (right-hand traffic) counter-clockwise.
name: campus
description: 427 m loop, left and right bends, 5.5 m asphalt, grass verges, some trees and buildings
road: &road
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
sun: {azimuth_deg: 210.0, elevation_deg: 50.0, irradiance: 1.0}
sky: {irradiance: 0.25}
clouds: {cover: 0.2, period_s: 60.0, seed: 1}
tree_rows:
  - {s_from_m: 20.0, s_to_m: 70.0, spacing_m: 12.0, lateral_m: 7.0}
  - {s_from_m: 250.0, s_to_m: 300.0, spacing_m: 15.0, lateral_m: -7.5}
obstacles:
  - {kind: building, at: {s_m: 140.0, lateral_m: 18.0}, length_m: 30.0, width_m: 12.0, height_m: 8.0}
  - {kind: building, at: {s_m: 330.0, lateral_m: -20.0}, length_m: 25.0, width_m: 10.0, height_m: 10.0}
patches:
  - {material: asphalt_worn, s_m: 110.0, lateral_m: -1.0, length_m: 6.0, width_m: 2.0}
  - {material: gravel, s_m: 180.0, lateral_m: -4.5, length_m: 10.0, width_m: 2.5}
start: {s_m: 2.0}
texture_seed: 11

# A narrow service lane, 3.6 m between concrete kerbs, gravel verges, tight bends: little room on
# either side of the 1.1 m truck.
name: narrow
description: 3.6 m lane between kerbs, gravel verges, tight left and right bends, open ends
road:
  start_x_m: 0.0
  start_y_m: 0.0
  start_heading_deg: 0.0
  width_m: 3.6
  closed: false
  surface: asphalt_dark
  verge_left: gravel
  verge_right: gravel
  kerb: {width_m: 0.15, left: true, right: true}
  traffic: right
  segments:
    - {straight_m: 40.0}
    - {radius_m: 9.0, angle_deg: 90.0}
    - {straight_m: 25.0}
    - {radius_m: 10.0, angle_deg: -120.0}
    - {straight_m: 30.0}
    - {radius_m: 12.0, angle_deg: 60.0}
    - {straight_m: 60.0}
    - {radius_m: 8.0, angle_deg: -90.0}
    - {straight_m: 40.0}
sun: {azimuth_deg: 150.0, elevation_deg: 45.0, irradiance: 1.0}
sky: {irradiance: 0.25}
obstacles:
  - {kind: wall, at: {s_m: 10.0, lateral_m: 3.5}, length_m: 25.0, width_m: 0.3, height_m: 2.5}
  - {kind: post, at: {s_m: 90.0, lateral_m: -2.3}, radius_m: 0.08, height_m: 1.2}
  - {kind: wall, at: {s_m: 150.0, lateral_m: -3.2}, length_m: 40.0, width_m: 0.3, height_m: 2.5}
start: {s_m: 2.0}
texture_seed: 14

# The campus loop with things on the road the truck must skirt: pallets, boxes, a person standing
# and one crossing, a parked van half on the verge. Every obstacle leaves at least 2.5 m of road
# free on one side.
name: obstacles
description: campus loop with pallets, boxes, people (one walking) and a parked van on the road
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
sun: {azimuth_deg: 210.0, elevation_deg: 50.0, irradiance: 1.0}
sky: {irradiance: 0.25}
obstacles:
  - {kind: pallet, at: {s_m: 25.0, lateral_m: -1.4}, length_m: 1.2, width_m: 0.8, height_m: 0.15}
  - {kind: box, at: {s_m: 27.0, lateral_m: -1.4}, length_m: 0.8, width_m: 0.8, height_m: 0.9}
  - {kind: box, at: {s_m: 60.0, lateral_m: -1.0}, length_m: 1.0, width_m: 1.2, height_m: 1.2}
  - {kind: person, at: {s_m: 100.0, lateral_m: -1.5}, radius_m: 0.25, height_m: 1.75}
  - {kind: person, at: {s_m: 150.0, lateral_m: -4.0}, radius_m: 0.25, height_m: 1.7, speed_mps: 0.6,
     waypoints: [{s_m: 150.0, lateral_m: -0.5}], colour: [0.5, 0.1, 0.1]}
  - {kind: vehicle, at: {s_m: 205.0, lateral_m: -2.8}, length_m: 4.5, width_m: 1.9, height_m: 1.9}
  - {kind: pallet, at: {s_m: 300.0, lateral_m: 1.2}, length_m: 1.2, width_m: 1.0, height_m: 1.0}
  - {kind: box, at: {s_m: 360.0, lateral_m: -1.6}, length_m: 0.6, width_m: 0.6, height_m: 0.6}
start: {s_m: 2.0}
texture_seed: 13

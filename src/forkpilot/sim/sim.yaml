# Parameters of the simulator (forkpilot.sim). Geometry of the truck and its sensor mounts comes
# from the vehicle spec; the world from the scenario file.
rates:
  camera_hz: 10.0            # colour camera frames (sensors/camera)
  ir_hz: 10.0                # laser-stripe infrared camera frames (sensors/laser)
  sonar_hz: 10.0             # ultrasonic sweeps (sensors/sonar)
  camera: true               # a disabled sensor publishes nothing
  ir: true
  sonar: true
world:
  offset_raster_m: 0.2       # cell of the lateral-offset field (bilinear: exact on straights)
  shadow_raster_m: 0.1       # cell of the baked shadow map of static casters
  penumbra_m: 0.06           # blur of shadow edges (sun disc 0.53 deg x caster height)
  margin_m: 30.0             # rasters extend this far beyond the road
  max_view_m: 120.0          # objects farther than this from the truck are not drawn
  texture_cell_m: 0.02       # cell of the tiled surface texture
  albedo_raster_m: 0.05      # cell of the baked albedo map the cameras read in one lookup
  albedo_max_cells: 30000000 # larger worlds get a coarser albedo map (memory bound)
  occupancy_resolution_m: 0.1
materials:                   # linear albedo (RGB) under white light, near-infrared albedo, texture contrast
  asphalt:      {rgb: [0.13, 0.13, 0.135], ir: 0.16, texture: 0.10}
  asphalt_dark: {rgb: [0.08, 0.08, 0.085], ir: 0.10, texture: 0.08}
  asphalt_worn: {rgb: [0.18, 0.175, 0.17], ir: 0.25, texture: 0.16}
  grass:        {rgb: [0.10, 0.22, 0.05], ir: 0.45, texture: 0.25}
  grass_dry:    {rgb: [0.25, 0.25, 0.10], ir: 0.40, texture: 0.25}
  gravel:       {rgb: [0.22, 0.21, 0.19], ir: 0.33, texture: 0.30}
  concrete:     {rgb: [0.40, 0.40, 0.38], ir: 0.40, texture: 0.06}
  earth:        {rgb: [0.28, 0.20, 0.13], ir: 0.30, texture: 0.20}
objects:                     # default colours of solid things (RGB albedo) and their NIR albedo
  box:      {rgb: [0.45, 0.32, 0.18], ir: 0.55}
  pallet:   {rgb: [0.55, 0.42, 0.26], ir: 0.55}
  vehicle:  {rgb: [0.55, 0.08, 0.06], ir: 0.35}
  wall:     {rgb: [0.45, 0.43, 0.40], ir: 0.42}
  building: {rgb: [0.55, 0.48, 0.38], ir: 0.45}
  person:   {rgb: [0.15, 0.20, 0.45], ir: 0.40}
  post:     {rgb: [0.60, 0.60, 0.60], ir: 0.50}
  trunk:    {rgb: [0.20, 0.14, 0.08], ir: 0.35}
  canopy:   {rgb: [0.06, 0.16, 0.04], ir: 0.45}
camera:
  exposure: auto             # auto | fixed
  gain: 700.0                # digital number per unit radiance when fixed (start value when auto)
  target_mean: 90.0          # auto exposure: mean of the lower half of the frame [DN]
  auto_rate: 0.5             # fraction of the log-exposure error corrected per frame
  min_gain: 20.0
  max_gain: 4000.0
  noise_std: 1.5             # read noise [DN]
  shot_noise: 0.08           # photon noise: std = shot_noise * sqrt(DN)
  k1: 0.0                    # radial distortion (OpenCV model); 0 = ideal pinhole
  k2: 0.0
  render_from_row_fraction: 0.5  # frames the simulator node publishes: rows above this fraction of the height
                                 # are not rendered (0, black). 0.5: only the road tracker's active zone (the lower
                                 # half, paper 4), the closed loop's only reader; 0.0: whole frames. Ignored with
                                 # k1/k2; above 0.5 it changes the auto exposure (mean of the lower half)
ir:
  laser_peak: 12000.0        # stripe peak [DN] on albedo 1 at 1 m, before speckle and saturation
  sheet_sigma_m: 0.002       # Gaussian half-thickness of the laser sheet
  divergence_rad: 0.0005     # growth of the sheet thickness with distance
  min_sigma_px: 0.7          # optics blur: the stripe is never thinner than this in the image
  speckle_looks: 6.0         # gamma-distributed speckle: contrast 1 / sqrt(looks)
  sun_gain: 60.0             # background [DN] of albedo 1 in full sun through the band-pass filter
  noise_std: 2.0             # read noise [DN]
  background_scale: 8        # the background (sunlight, shadows) is rendered at 1/scale and upsampled
  fan_samples: 1000          # rays traced across the laser fan
  max_range_m: 12.0
sonar:
  absorption_db_per_m: 1.6   # air absorption at 50 kHz, 20 C, ~50 % humidity
  reference_range_m: 1.0     # an ideal wall at this range (round trip 2 m) gives amplitude 1
  wall_reflectivity: 0.9
  edge_coefficient: 0.25     # diffraction strength of an edge or corner relative to a wall
  cylinder_coefficient: 0.6  # strength of a cylinder's specular glint (people, posts, trunks)
  min_reflector_height_m: 0.2  # lower things pass under the beams
  duration_s: 0.032          # listening time of a sweep (5 m round trip = 29 ms)
  temperature_c: 20.0
  max_paths: 12              # strongest arrivals kept per emitter-receiver pair
truck:
  slip_std: 0.01             # longitudinal slip (fraction of wheel speed), slowly varying
  slip_tau_s: 2.0            # correlation time of the slip
  collision_every: 1         # check the footprint every n steps (1 = every 10 ms)

# The paper's maritime scenario (Fig. 23): a leader ship on the sea surface followed by four
# mini-submarines in a pyramid below it, searching a coastal zone.
#
# The DEM is a SYNTHETIC topobathy raster (land and seabed in one file) made by
# scripts/make_topobathy.py: a coast on the west, a shelf falling eastwards, a shoal rising to
# ~-28 m in the middle of the search area and a rocky islet to the north. The ship keeps
# surface.coast_clearance_m from land; the submarines fly their nominal depth (the pyramid's
# vertical offset, spacing_m / 2 = 45 m) and rise over the shoal, never shallower than
# min_depth_m nor closer to the seabed than seabed_clearance_m; the formation moves at a speed
# every member can keep (the submarines' 2.5 m/s, less room for their vertical rate).
name: coast-ship
seed: 23

terrain:
  dem: coast_topobathy.tif
  cell_m: 25
  cell_z_m: 10
  margin_m: 1200
  sea_level_m: 0.0

probability:
  gaussians:
    crs: EPSG:4326
    components:
      - {mean: [-0.9200, 37.6070], sigma_m: [420, 220], angle_deg: 70, weight: 0.6}
      - {mean: [-0.9232, 37.6138], sigma_m: [300, 180], angle_deg: 20, weight: 0.4}

area: {mass: 0.6}

coverage:
  lane_spacing_m: 120

flight:
  vehicle: surface                 # the leader: a small survey vessel
  max_speed_mps: 4.0
  max_accel_mps2: 0.4
  turn_radius_m: 40
  height_agl_m: 60                 # the planning height over the sea surface (not flown)
  min_agl_m: 30

surface:
  coast_clearance_m: 150

smoothing: {tube_radius_m: 60, saturation_m: 60}

formation:
  shape: pyramid
  spacing_m: 90
  min_separation_m: 40
  cycle_s: 20
  followers:                       # every follower: a mini-submarine (ArduSub)
    vehicle: underwater
    max_speed_mps: 2.5
    max_climb_mps: 0.5
    max_descent_mps: 0.5
    max_accel_mps2: 0.3
    min_depth_m: 8
    seabed_clearance_m: 10

output:
  dir: ../out/coast-ship
  formats: [geojson, csv, plan, waypoints, png, html]

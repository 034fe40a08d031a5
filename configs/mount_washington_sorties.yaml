# Mount Washington sorties demo (issue 12): the paper's demo search (configs/mount_washington.yaml,
# same DEM, probability and formation) flown as a crew flies it: take-off from a site
# in the valley west of the summit, transit over the massif, the survey cut into sorties that fit one battery,
# return and landing, with a temporary flight restriction across part of the southern zone and
# a radio mast in the western one. `make demo MISSION=configs/mount_washington_sorties.yaml`.
name: mount-washington-sorties
seed: 7

terrain:
  dem: ../dem/mount_washington.tif
  cell_m: 15
  cell_z_m: 15

probability:
  raster: poc_mount_washington.tif
  components: auto
  max_components: 6
  n_samples: 20000

area: {mass: 0.9}

coverage:
  lane_spacing_m: 150

launch:
  at: [-71.3198, 44.2694]            # the crew's site, on the valley floor west of the summit (940 m)
landing:
  return: land                       # land at the launch site (rtl: NAV_RETURN_TO_LAUNCH)

# An Autel EVO Max 4T-class quadcopter (23 m/s, climbs 8 m/s, descends 6 m/s, 42 min of flight),
# planned on a 30 min battery. Over this massif (1,400 m of relief) transit is limited by the
# vertical rates: the farthest lane (on the north-eastern ridge, 5 km over the summit) needs
# about 1,850 s of endurance with the default 20 % reserve (fm2plan says so), hence 15 %.
flight:
  height_agl_m: 60
  min_agl_m: 30
  max_speed_mps: 22
  cruise_speed_mps: 20
  max_climb_mps: 8
  max_descent_mps: 6
  endurance_s: 1800                  # airborne time one battery allows
  reserve: 0.15                      # kept in reserve: each sortie flies at most 1,530 s
  turnaround_s: 600                  # battery swap on the ground between sorties

airspace:
  no_fly: mount_washington_no_fly.geojson        # never entered, at any altitude
  obstacles: mount_washington_obstacles.geojson  # a 100 m mast: kept min_separation_m away

smoothing: {tube_radius_m: 45, saturation_m: 30}

formation:
  shape: triangle
  spacing_m: 100
  min_separation_m: 50
  cycle_s: 5

output:
  dir: ../out/mount-washington-sorties
  formats: [geojson, csv, plan, waypoints, gpx, posterior, png, html]

# Mount Washington sorties demo (issue 12): the paper's demo search (configs/mount_washington.yaml,
# same DEM, probability and formation) flown as a crew flies it: take-off from a site
# on the col between the zones, transit over the massif, the survey cut into sorties that fit one battery,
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
  spacing_m: 150

launch:
  at: [-71.3050, 44.2780]            # the crew's site, on the col between the zones (1,360 m)
landing:
  return: land                       # land at the launch site (rtl: NAV_RETURN_TO_LAUNCH)

# A DJI M30T-class quadcopter (23 m/s, climbs 6 m/s, descends 5 m/s): flown at 20 m/s at most.
# Over this massif (1,400 m of relief) transit is limited by the vertical rates: the farthest
# lane needs about 1,850 s of endurance with the default 20 % reserve (fm2plan says so), hence
# 15 %; from the valley floor west of the summit (-71.3198, 44.2694; 940 m) it needs about 1,900 s.
flight:
  height_agl_m: 60
  min_agl_m: 30
  max_speed_mps: 20
  cruise_speed_mps: 18
  max_climb_mps: 6
  max_descent_mps: 5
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
  formats: [geojson, csv, plan, waypoints, gpx, png, html]

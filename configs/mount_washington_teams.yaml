# Two teams over the Mount Washington demo (configs/mount_washington_sorties.yaml's massif, zones
# and airspace): the zones are split into sectors between a crew in the western valley and one at
# the south-eastern road, each flying a triangle of three UAVs in sorties from its own site.
# `fm2plan run` plans the teams in parallel (--workers) and writes one folder per team beside the
# operation's mission.png / mission.html. Paths resolve against this file's folder.
name: mount-washington-teams
seed: 7
terrain:
  dem: ../dem/mount_washington.tif
  cell_m: 15
probability:
  raster: poc_mount_washington.tif
  components: auto
  max_components: 6
  n_samples: 20000
area:
  mass: 0.9
coverage:
  pattern: paper
  lane_spacing_m: 150
launch:
  at: [-71.3198, 44.2694]            # the default site; each team names its own below
landing:
  return: land

flight:
  height_agl_m: 60
  min_agl_m: 30
  max_speed_mps: 22
  cruise_speed_mps: 20
  max_climb_mps: 8
  max_descent_mps: 6
  endurance_s: 1800
  reserve: 0.15
  turnaround_s: 600

airspace:
  no_fly: mount_washington_no_fly.geojson
  obstacles: mount_washington_obstacles.geojson

smoothing: {tube_radius_m: 45, saturation_m: 30}

formation:
  shape: triangle
  spacing_m: 100
  min_separation_m: 50
  cycle_s: 5

teams:
  - name: west
    launch: {at: [-71.3198, 44.2694]}        # the valley floor west of the summit
  - name: south-east
    launch: {at: [-71.2578, 44.2442]}        # the road south-east of the summit

output:
  dir: ../out/mount-washington-teams

# Mount Washington demo (paper Section 4, Figs. 7-13): a UAV triangle formation sweeps three
# disjoint search zones over a SYNTHETIC Presidential-Range-like massif (dem/README.md).
# Both data files are made by scripts/make_demo_data.py. Paths resolve against this file's folder.
name: mount-washington
seed: 7

terrain:
  dem: ../dem/mount_washington.tif   # 550 x 550 cells of 15 m, UTM 19N (EPSG:32619), float32 metres
  cell_m: 15                         # planning grid cell in x and y, metres
  cell_z_m: 15                       # vertical cell of the 3D smoothing grid, metres
  # crs: EPSG:32619                  # planning CRS override (default: the DEM's own, it is metric)
  # margin_m: 1000                   # margin around the probability input: the DEM is read there

probability:                         # exactly one of raster | gaussians | samples
  raster: poc_mount_washington.tif   # EPSG:4326, uint8 0..250: reprojected and normalised on read
  # gaussians: {crs: EPSG:4326, components: [{mean: [-71.33, 44.29], sigma_m: [800, 280],
  #             angle_deg: 35, weight: 0.4}, ...]}
  # samples: drift.csv               # lon,lat (or x,y with crs:) per line, optional weight
  components: auto                   # mixture size for `fit`: auto (BIC) or an integer
  max_components: 6
  n_samples: 20000                   # weighted draws from the raster fed to the EM fit

area: {mass: 0.9}                    # smallest region holding 90% of the probability; or {density: ...}

coverage:
  lane_spacing_m: 150                     # track spacing; or sensor: {fov_deg: 60, overlap: 0.2}
  start: [-71.2578, 44.2442]         # launch point in the valley south-east of the summit
  pattern: paper                     # the paper's zigzag (the README's figures and durations); the default, pos: the formation abreast, densest ground first

flight: {height_agl_m: 60, min_agl_m: 30, max_speed_mps: 12}

smoothing: {tube_radius_m: 45, saturation_m: 30}

formation:
  shape: triangle                    # leader-only | line | triangle | pyramid | custom
  spacing_m: 100
  # offsets_m: [[-100, -80, 0], [-100, 80, 0]]   # shape: custom only: [back, right, up], metres
  min_separation_m: 50
  cycle_s: 5                         # replanning cycle, seconds of flight
  # window_m: 300                    # local FM² window half-width (default from spacing)

output:
  dir: ../out/mount-washington
  formats: [geojson, csv, plan, waypoints, gpx, posterior, png, html]

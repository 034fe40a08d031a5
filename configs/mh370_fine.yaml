# MH370-like maritime search, fine variant (issue 15: the speed benchmark's big mission): 500 m
# cells and 5 km lanes; otherwise configs/mh370.yaml.
# MH370-like maritime search (paper Figs. 17-18 and 23): a long curved zone of overlapping
# Gaussians along the "7th arc" in the southern Indian Ocean, over a flat sea surface.
#
# The components are ILLUSTRATIVE, not an official search area: their means lie on the small circle
# of radius ~4 924 km around the Inmarsat-3F1 sub-satellite point (0°, 64.5°E) through 35.6°S
# 92.8°E, every 100 km, then bowed up to 45 km away from the satellite in the middle; each major axis
# follows the curve (angle_deg counter-clockwise from east). Seven components, ~600 km of arc.
name: mh370-fine
seed: 370

terrain:
  flat: 0.0                          # sea surface, metres; no DEM needed
  cell_m: 500                        # fine planning cells: the grid is ~1,630 x 1,490 cells
  cell_z_m: 100
  margin_m: 20000                    # around the probability input's extent (means ± 4 sigma)

probability:
  gaussians:
    crs: EPSG:4326
    components:
      - {mean: [90.254, -37.357], sigma_m: [50000, 18000], angle_deg: 25.3, weight: 0.08}
      - {mean: [91.308, -36.961], sigma_m: [50000, 18000], angle_deg: 28.8, weight: 0.12}
      - {mean: [92.271, -36.472], sigma_m: [50000, 18000], angle_deg: 35.8, weight: 0.17}
      - {mean: [93.139, -35.897], sigma_m: [50000, 18000], angle_deg: 43.0, weight: 0.22}
      - {mean: [93.907, -35.239], sigma_m: [50000, 18000], angle_deg: 50.0, weight: 0.18}
      - {mean: [94.570, -34.505], sigma_m: [50000, 18000], angle_deg: 56.9, weight: 0.13}
      - {mean: [95.126, -33.698], sigma_m: [50000, 18000], angle_deg: 60.1, weight: 0.10}
  components: auto
  max_components: 8

area: {mass: 0.85}

coverage:
  pattern: paper                         # the paper's scenario: its pyramid, followers below the leader; pos flies them abreast at the flight height
  lane_spacing_m: 5000                    # 5 km lanes: the fine sweep of the arc (~8,500 km of leader path)
  start: [92.0, -35.0]               # arrival point of the search group (north of the arc)

# The leader with four followers in a pyramid below it (paper Fig. 23). The followers fly
# spacing_m/2 = 500 m below the leader, so the leader keeps 800 m above the sea.
flight: {height_agl_m: 800, min_agl_m: 150, max_speed_mps: 25}

smoothing: {tube_radius_m: 2000, saturation_m: 1500}

formation:
  shape: pyramid
  spacing_m: 1000
  min_separation_m: 300
  cycle_s: 60

output:
  dir: ../out/mh370-fine
  formats: [geojson, csv, plan, waypoints, gpx, posterior, png, html]

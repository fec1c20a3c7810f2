# Small local mission for the mission manager tests: 3 km square, two Rascals with goals,
# T1 present next to its second location (seen on the first pass: probability 1), T2 absent.
format: aerospline.mission/1
name: small-two-uav
origin: {lat_deg: 35.76, lon_deg: -120.80}
area:
  - {north_m: -1500, east_m: -1500}
  - {north_m: -1500, east_m: 1500}
  - {north_m: 1500, east_m: 1500}
  - {north_m: 1500, east_m: -1500}
wind: {speed_mps: 3, from_deg: 45, gust_mps: 0.5}
network: {rate_hz: 5, packet_loss: 0.1, range_m: null}
vehicles:
  - id: uav1
    airframe: rascal
    start: {north_m: -1200, east_m: -1200, heading_deg: 45}
    goal: {north_m: -1200, east_m: -1200}
    time_budget_s: 700
    sensor: {footprint_radius_m: 150, detection_probability: 1.0}
  - id: uav2
    airframe: rascal
    start: {north_m: -1200, east_m: -900, heading_deg: 45}
    goal: {north_m: -1200, east_m: -900}
    time_budget_s: 700
    sensor: {footprint_radius_m: 150, detection_probability: 1.0}
targets:
  - id: T1
    locations:
      - {north_m: 800, east_m: -800}
      - {north_m: 900, east_m: 900}
    true_location: {north_m: 910, east_m: 880}
    confirm_orbit_s: 30
  - id: T2
    locations:
      - {north_m: -300, east_m: 1000}

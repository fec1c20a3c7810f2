# Crossing case for separation (docs/separation.md): uav1 flies north, uav2 east, both through
# the origin at the same time at one altitude. Each vehicle's goal makes its straight line
# through its own location the shortest route (swapping the locations costs about 280 m more),
# so the routes are the only ones and cross. No wind, T1 absent: both locations get covered.
format: aerospline.mission/1
name: crossing
area:
  - {north_m: -2000, east_m: -2000}
  - {north_m: -2000, east_m: 2000}
  - {north_m: 2000, east_m: 2000}
  - {north_m: 2000, east_m: -2000}
wind: {speed_mps: 0, from_deg: 0, gust_mps: 0}
network: {rate_hz: 5, packet_loss: 0.1, range_m: null}
vehicles:
  - id: uav1
    airframe: rascal
    start: {north_m: -1000, east_m: 0, heading_deg: 0}
    goal: {north_m: 1500, east_m: 0}
    time_budget_s: 400
    sensor: {footprint_radius_m: 150, detection_probability: 1.0}
  - id: uav2
    airframe: rascal
    start: {north_m: 0, east_m: -1000, heading_deg: 90}
    goal: {north_m: 0, east_m: 1500}
    time_budget_s: 400
    sensor: {footprint_radius_m: 150, detection_probability: 1.0}
targets:
  - id: T1
    locations:
      - {north_m: 600, east_m: 0}
      - {north_m: 0, east_m: 600}

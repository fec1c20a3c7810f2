# Head-on case for separation (docs/separation.md): uav1 flies north, uav2 south on the same
# line at one altitude, meeting near the origin about 45 s after the start. No delay separates
# two aircraft on one line in opposite directions and the mission allows no altitude layers:
# one of them is re-routed around the other (a resolution by route). No wind, T1 absent.
format: aerospline.mission/1
name: head-on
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
    start: {north_m: 1000, east_m: 0, heading_deg: 180}
    goal: {north_m: -1500, east_m: 0}
    time_budget_s: 400
    sensor: {footprint_radius_m: 150, detection_probability: 1.0}
targets:
  - id: T1
    locations:
      - {north_m: 600, east_m: 0}
      - {north_m: -600, east_m: 0}

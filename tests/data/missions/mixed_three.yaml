# A mixed team for the mixed-airframe tests: a Rascal (22 m/s, 30 deg, 1 s roll), a J3Cub
# (30 m/s, 30 deg, 0.09 s) and a slower custom airframe (21 m/s in a 16-26 m/s band, 28 deg,
# 35 deg/s, 0.5 s), each back to its start; T1 present next to its third location (seen on the
# first pass: probability 1), confirmed by a 30 s orbit.
format: aerospline.mission/1
name: mixed-three
area:
  - {north_m: -2500, east_m: -2500}
  - {north_m: -2500, east_m: 2500}
  - {north_m: 2500, east_m: 2500}
  - {north_m: 2500, east_m: -2500}
wind: {speed_mps: 4, from_deg: 120, gust_mps: 0.5}
network: {rate_hz: 5, packet_loss: 0.2, range_m: null}
vehicles:
  - id: rascal1
    airframe: rascal
    start: {north_m: -2000, east_m: -1000, heading_deg: 0}
    goal: {north_m: -2000, east_m: -1000}
    time_budget_s: 900
    sensor: {footprint_radius_m: 150, detection_probability: 1.0}
  - id: cub1
    airframe: j3cub
    start: {north_m: -2000, east_m: 0, heading_deg: 0}
    goal: {north_m: -2000, east_m: 0}
    time_budget_s: 900
    sensor: {footprint_radius_m: 150, detection_probability: 1.0}
  - id: slow1
    airframe: {name: slow, speed_mps: 21, min_speed_mps: 16, max_speed_mps: 26,
               max_bank_deg: 28, max_roll_rate_dps: 35, roll_time_constant_s: 0.5}
    start: {north_m: -2000, east_m: 1000, heading_deg: 0}
    goal: {north_m: -2000, east_m: 1000}
    time_budget_s: 900
    sensor: {footprint_radius_m: 150, detection_probability: 1.0}
targets:
  - id: T1
    locations:
      - {north_m: 900, east_m: -1200}
      - {north_m: 1200, east_m: 0}
      - {north_m: 900, east_m: 1200}
    true_location: {north_m: 920, east_m: 1180}
    confirm_orbit_s: 30

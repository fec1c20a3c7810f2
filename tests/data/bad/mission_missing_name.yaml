# Deliberately broken: required key name absent.
format: aerospline.mission/1
area:
  - {north_m: -1000, east_m: -1000}
  - {north_m: -1000, east_m: 1000}
  - {north_m: 1000, east_m: 1000}
  - {north_m: 1000, east_m: -1000}
no_fly_zones:
  - name: tower
    polygon:
      - {north_m: 100, east_m: 100}
      - {north_m: 100, east_m: 300}
      - {north_m: 300, east_m: 300}
      - {north_m: 300, east_m: 100}
    buffer_m: 50
wind: {speed_mps: 4, from_deg: 45, gust_mps: 1}
network: {rate_hz: 5, packet_loss: 0.1, range_m: null}
vehicles:
  - id: uav1
    airframe: {speed_mps: 20, min_speed_mps: 16, max_speed_mps: 26, max_bank_deg: 30, max_roll_rate_dps: 45, roll_time_constant_s: 1}
    start: {north_m: -800, east_m: -800, heading_deg: 0}
    time_budget_s: 600
    sensor: {footprint_radius_m: 120, detection_probability: 0.8}
  - id: uav2
    airframe: rascal
    start: {north_m: -800, east_m: -700, heading_deg: 0}
    goal: {north_m: -800, east_m: -700}
    time_budget_s: 600
    sensor: {footprint_radius_m: 150, detection_probability: 0.9}
targets:
  - id: T1
    locations:
      - {north_m: 500, east_m: -500}
      - path: [{north_m: -200, east_m: 600}, {north_m: 600, east_m: 600}]
  - id: T2
    locations:
      - {north_m: -500, east_m: 500}
faults:
  - {vehicle: uav2, lost_at_s: 120}

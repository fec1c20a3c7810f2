# The embedded default mission shared by every aerospline command (format: mission-format.md).
# Two Rascal-class aircraft over a Camp Roberts-like range in central California: launch and
# recovery at the south-west corner, three targets in priority order (T2 has a road traverse),
# one no-fly zone with a 50 m buffer, 6 m/s wind from the north-east. Every target's simulated
# true location lies within the sensor footprint of one of its probable locations, so a run
# shows detection, the confirmation orbit and re-tasking.
format: aerospline.mission/1
name: camp-roberts-demo
origin: {lat_deg: 35.76, lon_deg: -120.80}
altitude_m: 120

area:                                   # about 7.2 km north-south by 7.4 km east-west
  - {lat_deg: 35.730, lon_deg: -120.838}
  - {lat_deg: 35.728, lon_deg: -120.790}
  - {lat_deg: 35.742, lon_deg: -120.762}
  - {lat_deg: 35.788, lon_deg: -120.760}
  - {lat_deg: 35.793, lon_deg: -120.800}
  - {lat_deg: 35.780, lon_deg: -120.840}

no_fly_zones:
  - name: range control
    buffer_m: 50
    polygon:
      - {lat_deg: 35.757, lon_deg: -120.797}
      - {lat_deg: 35.757, lon_deg: -120.789}
      - {lat_deg: 35.764, lon_deg: -120.788}
      - {lat_deg: 35.765, lon_deg: -120.796}

wind: {speed_mps: 6, from_deg: 45, gust_mps: 1.5}
network: {rate_hz: 5, packet_loss: 0.1, range_m: null}

vehicles:
  - id: uav1
    airframe: rascal
    start: {lat_deg: 35.7380, lon_deg: -120.8250, heading_deg: 45}
    goal: {lat_deg: 35.7380, lon_deg: -120.8250}
    time_budget_s: 1700
    sensor: {footprint_radius_m: 150, detection_probability: 0.9}
  - id: uav2
    airframe: rascal
    start: {lat_deg: 35.7365, lon_deg: -120.8210, heading_deg: 45}
    goal: {lat_deg: 35.7365, lon_deg: -120.8210}
    time_budget_s: 1700
    sensor: {footprint_radius_m: 150, detection_probability: 0.9}

targets:                                # priority order: T1 first
  - id: T1
    locations:
      - {lat_deg: 35.7720, lon_deg: -120.8150}
      - {lat_deg: 35.7480, lon_deg: -120.7780}
      - {lat_deg: 35.7810, lon_deg: -120.7750}
    true_location: {lat_deg: 35.7813, lon_deg: -120.7754}
    confirm_orbit_s: 60
  - id: T2
    locations:
      - path:                           # the range road, flown along
          - {lat_deg: 35.7350, lon_deg: -120.8000}
          - {lat_deg: 35.7450, lon_deg: -120.8060}
          - {lat_deg: 35.7520, lon_deg: -120.8120}
      - {lat_deg: 35.7750, lon_deg: -120.7900}
      - {lat_deg: 35.7400, lon_deg: -120.7700}
    true_location: {lat_deg: 35.7452, lon_deg: -120.8063}
    confirm_orbit_s: 60
  - id: T3
    locations:
      - {lat_deg: 35.7800, lon_deg: -120.8280}
      - {lat_deg: 35.7650, lon_deg: -120.8300}
      - {lat_deg: 35.7520, lon_deg: -120.7900}
    true_location: {lat_deg: 35.7652, lon_deg: -120.8297}
    confirm_orbit_s: 60

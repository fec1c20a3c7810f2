# Deliberately broken: latitude 123.0.
format: aerospline.mission/1
name: bad-geo
origin: {lat_deg: 35.76, lon_deg: -120.80}
area:
  - {lat_deg: 35.75, lon_deg: -120.81}
  - {lat_deg: 35.75, lon_deg: -120.79}
  - {lat_deg: 35.77, lon_deg: -120.79}
  - {lat_deg: 35.77, lon_deg: -120.81}
vehicles:
  - id: uav1
    start: {lat_deg: 35.752, lon_deg: -120.808, heading_deg: 90}
    time_budget_s: 900
  - id: uav2
    start: {lat_deg: 123.0, lon_deg: -120.806, heading_deg: 90}
    time_budget_s: 900
targets:
  - id: T1
    locations:
      - {lat_deg: 35.765, lon_deg: -120.805}
      - path: [{lat_deg: 35.755, lon_deg: -120.795}, {lat_deg: 35.765, lon_deg: -120.795}]

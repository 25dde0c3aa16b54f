# A small labelled suite: healthy runs and each crack grade appearing after the monitor's
# default baseline (10.25 s at 2400 rpm). gear-sim scenario config/scenarios/smoke.yaml --out DIR
runs:
  - name: healthy
    duration_s: 15
    seeds: [1, 2]
  - name: crack_0.5mm
    duration_s: 15
    seeds: [101]
    crack: [{time_s: 11, depth_mm: 0.5}]
  - name: crack_1.0mm
    duration_s: 15
    seeds: [102]
    crack: [{time_s: 11, depth_mm: 1.0}]
  - name: crack_1.5mm
    duration_s: 15
    seeds: [103]
    crack: [{time_s: 11, depth_mm: 1.5}]
  - name: crack_2.0mm
    duration_s: 15
    seeds: [104]
    crack: [{time_s: 11, depth_mm: 2.0}]
  - name: growing
    duration_s: 20
    seeds: [105]
    crack:
      - {time_s: 11, depth_mm: 0.5}
      - {time_s: 13, depth_mm: 1.0}
      - {time_s: 15, depth_mm: 1.5}
      - {time_s: 17, depth_mm: 2.0}

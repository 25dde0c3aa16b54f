# The shipped benchmark suite (README, "Scoring detectors"): healthy running under varying
# conditions for false alarms per hour, each crack grade at three noise levels, a crack met on a
# speed ramp and after a load step, and a slowly growing crack. Every run starts with 12 s of
# healthy running at 2400 rpm so that a detector can learn its reference (the built-in monitor
# needs 10.25 s). All runs wander like a real drive (+-0.5 % speed wander as the demo, twice its
# jitter and torque band: +-0.1 % and +-2 %).
#
#   gear-sim scenario config/scenarios/benchmark.yaml --out suite
#   gear-monitor score suite --detector gear_monitor.scoring.detectors:MonitorDetector
runs:
  - name: healthy_varying
    duration_s: 300
    seeds: [1, 2, 3]
    profile: &drive {speed_wander_fraction: 0.005, speed_jitter_fraction: 0.001, torque_band_fraction: 0.02}
    torque_steps:       # inside the monitor's +-10 % torque tolerance, then outside it and back
      - {time_s: 60, torque_Nm: 0.60}
      - {time_s: 90, torque_Nm: 0.65}
      - {time_s: 120, torque_Nm: 0.62}
      - {time_s: 180, torque_Nm: 0.80}
      - {time_s: 190, torque_Nm: 0.62}
    speed_steps:        # a slow drift inside the +-3 % speed tolerance, a ramp outside it and back
      - {time_s: 40, speed_rpm: 2440, ramp_s: 15}
      - {time_s: 70, speed_rpm: 2400, ramp_s: 15}
      - {time_s: 220, speed_rpm: 2600, ramp_s: 5}
      - {time_s: 240, speed_rpm: 2400, ramp_s: 5}
  - {name: grade1_noise1, duration_s: 20, seeds: [11], noise_std: 0.01, profile: *drive, crack: [{time_s: 12, depth_mm: 0.5}]}
  - {name: grade2_noise1, duration_s: 20, seeds: [12], noise_std: 0.01, profile: *drive, crack: [{time_s: 12, depth_mm: 1.0}]}
  - {name: grade3_noise1, duration_s: 20, seeds: [13], noise_std: 0.01, profile: *drive, crack: [{time_s: 12, depth_mm: 1.5}]}
  - {name: grade4_noise1, duration_s: 20, seeds: [14], noise_std: 0.01, profile: *drive, crack: [{time_s: 12, depth_mm: 2.0}]}
  - {name: grade1_noise5, duration_s: 20, seeds: [21], noise_std: 0.05, profile: *drive, crack: [{time_s: 12, depth_mm: 0.5}]}
  - {name: grade2_noise5, duration_s: 20, seeds: [22], noise_std: 0.05, profile: *drive, crack: [{time_s: 12, depth_mm: 1.0}]}
  - {name: grade3_noise5, duration_s: 20, seeds: [23], noise_std: 0.05, profile: *drive, crack: [{time_s: 12, depth_mm: 1.5}]}
  - {name: grade4_noise5, duration_s: 20, seeds: [24], noise_std: 0.05, profile: *drive, crack: [{time_s: 12, depth_mm: 2.0}]}
  - {name: grade1_noise20, duration_s: 20, seeds: [31], noise_std: 0.2, profile: *drive, crack: [{time_s: 12, depth_mm: 0.5}]}
  - {name: grade2_noise20, duration_s: 20, seeds: [32], noise_std: 0.2, profile: *drive, crack: [{time_s: 12, depth_mm: 1.0}]}
  - {name: grade3_noise20, duration_s: 20, seeds: [33], noise_std: 0.2, profile: *drive, crack: [{time_s: 12, depth_mm: 1.5}]}
  - {name: grade4_noise20, duration_s: 20, seeds: [34], noise_std: 0.2, profile: *drive, crack: [{time_s: 12, depth_mm: 2.0}]}
  - name: crack_on_ramp     # a 1 mm crack appears while the speed drifts by 2 % (inside the tolerance)
    duration_s: 25
    seeds: [41]
    profile: *drive
    speed_steps: [{time_s: 12, speed_rpm: 2448, ramp_s: 10}]
    crack: [{time_s: 15, depth_mm: 1.0}]
  - name: crack_after_load_step   # the load steps by +5 %, then a 1 mm crack appears
    duration_s: 25
    seeds: [42]
    profile: *drive
    torque_steps: [{time_s: 13, torque_Nm: 0.65}]
    crack: [{time_s: 16, depth_mm: 1.0}]
  - name: growing_paris     # 0.2 -> 2.0 mm over a minute, slow first, then fast
    duration_s: 80
    seeds: [51]
    profile: *drive
    crack_growth: {start_s: 12, end_s: 72, depth_from_mm: 0.2, depth_to_mm: 2.0, law: paris, paris_exponent: 3}

# Parameters of the crack monitor node (ros2 run gear_monitor monitor --ros-args --params-file
# config/monitor.yaml -r __ns:=/gearbox1). "/**/monitor" applies them to every node named
# "monitor", whatever its namespace (so one file can serve a launch of the simulator and the
# monitor). The values are the defaults; docs/monitor.md describes each. Doubles must be written
# with a decimal point (5.0, not 5): ROS rejects an integer for a double parameter at start-up.
/**/monitor:
  ros__parameters:
    # Fixed for the run (read-only once the node runs).
    # gearbox_name: gearbox1    # default: the namespace without '/', or "gearbox" (as the sim)
    gear_config: ""             # gear-pair YAML (mesh order = pinion teeth); "" = paper Table 2
    baseline_file: ""           # .npz from `gear-monitor baseline`; "" = learn from the stream
    channel: pinion_y_acc_m_s2  # block channel monitored
    points_per_revolution: 1024
    band_fraction: 0.390625     # analysed band / sample rate (fs / 2.56, the alias-free band)
    window_revolutions: 20      # revolutions per window (must match a baseline file's)
    hop_revolutions: 5          # revolutions between verdicts
    baseline_revolutions: 400   # healthy revolutions learned (>= window + 9 hops)
    settle_revolutions: 10      # skipped after the start and after each stream discontinuity
    queue_depth: 100            # block subscription history (5 s of 50 ms blocks)

    # Changeable at run time (ros2 param set /gearbox1/monitor k_warn 6.0).
    speed_rpm: 0.0              # 0 = operating point from the simulator's /diagnostics status
    torque_Nm: 0.0              # used when speed_rpm > 0
    stale_timeout_s: 2.0        # no block for this long -> STALE
    # Alarm settings; changing any restarts the windows and the alarm level (the baseline stays).
    k_warn: 5.0
    k_error: 10.0
    k_immediate: 50.0
    clear_ratio: 0.75
    raise_windows: 5
    clear_windows: 5
    speed_tolerance_fraction: 0.03
    torque_tolerance_fraction: 0.1
    indicators: [rms, variance, kurtosis, fm4, na4]

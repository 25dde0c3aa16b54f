# Parameters of the simulator node (ros2 run gear_vibration_sim sim --ros-args --params-file
# config/sim.yaml). "/**" applies them whatever the node's name and namespace. The values are the
# defaults; docs/ros_interface.md describes each. Doubles must be written with a decimal point
# (3000.0, not 3000): ROS rejects an integer for a double parameter at start-up.
/**:
  ros__parameters:
    # Fixed for the run (read-only once the node runs).
    gear_config: ""             # gear-pair YAML; "" = the paper's Table 2
    # gearbox_name: gearbox1    # default: the namespace without '/', or "gearbox"
    sample_rate_hz: 25600.0     # Hz
    block_duration_s: 0.05      # s per vibration/block message (1280 samples at 25.6 kHz)
    seed: -1                    # noise and profile seed; -1 = random (the seed used is logged)
    # Operating profile (docs/dynamics.md, "Operating conditions"): speed and torque vary about
    # their set points; fractions are half widths of the band, 0 = off (the default).
    speed_wander_fraction: 0.0  # slow speed wander, e.g. 0.005 (the demo's)
    speed_wander_time_s: 2.0    # its correlation time, s
    speed_jitter_fraction: 0.0  # fast speed jitter, e.g. 0.0005
    speed_jitter_time_s: 0.05   # s
    torque_band_fraction: 0.0   # torque variation, e.g. 0.05
    torque_time_s: 1.0          # s

    # Operating point, changeable at run time (ros2 param set /sim speed_rpm 3000.0).
    speed_rpm: 2400.0
    torque_Nm: 0.62
    noise_std: 0.05             # fraction of each channel's healthy RMS
    crack_depth_mm: 0.0         # 0 = healthy
    crack_angle_deg: 50.0
    cracked_tooth: 0

    # Crack growth: from each simulated time (s since the start) on, the crack has that depth
    # (and angle; leave the angles out to keep crack_angle_deg). ROS cannot read empty lists,
    # so "no schedule" is these lines left out.
    # crack_schedule_times_s: [10.0, 20.0, 30.0]
    # crack_schedule_depths_mm: [0.5, 1.0, 1.5]
    # crack_schedule_angles_deg: [50.0, 50.0, 50.0]

    # Start-up QoS overrides of the data topics (fully qualified topic name), e.g. 5 s of blocks:
    # qos_overrides:
    #   /gearbox1/vibration/block:
    #     publisher:
    #       depth: 100

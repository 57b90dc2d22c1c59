# Parameters of the lpv_model_server node (ros2 run lpv_model_server model_server --ros-args --params-file ...)
lpv_model_server:
  ros__parameters:
    grid_file: "grid.npz"        # reduced grid written by `lpv-grid build` (required)
    mach_topic: "mach"           # std_msgs/Float64 air-data Mach
    publish_policy: "on_change"  # on_change (with deadband) or rate (rate_hz)
    deadband: 0.0005             # Mach
    rate_hz: 50.0                # Hz, rate policy only
    out_of_envelope: "clamp"     # clamp (status CLAMPED) or hold (status HELD)
    excitation: "gust"           # wing-tip response: gust (1-cosine), impulse or step
    response_horizon: 2.0        # s
    response_dt: 0.01            # s
    response_rate_hz: 5.0        # Hz
    staleness_timeout: 0.5       # s
    stuck_timeout: 1.0           # s, an exactly repeated Mach for this long means a stuck source; 0 disables
    qos_depth: 10
    spin_mode: "wait"            # wait (no CPU when idle) or busy (polls: a whole core, lowest latency)

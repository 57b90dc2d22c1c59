# Parameters of the lpv_model_server node (ros2 run lpv_model_server model_server --ros-args --params-file ...).
# "/**": whatever namespace the node runs in (the launch file's namespace argument).
/**:
  ros__parameters:
    grid_file: "grid.npz"        # reduced grid written by `lpv-grid build` (required; ~/load_grid swaps it)
    autostart: true              # configure and activate at start; false: wait for a lifecycle manager
    mach_topic: "mach"           # std_msgs/Float64 air-data Mach (best effort: reliable publishers match too)
    input_topic: "lpv/scheduling_input"  # lpv_msgs/SchedulingInput: stamped, every axis by name
    publish_policy: "on_change"  # on_change (with deadband) or rate (rate_hz)
    deadband: 0.0005             # Mach
    rate_hz: 50.0                # Hz, rate policy only
    out_of_envelope: "clamp"     # clamp (status CLAMPED) or hold (status HELD)
    excitation: "gust"           # wing-tip response: gust (1-cosine), impulse or step
    response_horizon: 2.0        # s
    response_dt: 0.01            # s
    response_rate_hz: 5.0        # Hz
    staleness_timeout: 0.5       # s (node clock)
    stuck_timeout: 1.0           # s, an exactly repeated input for this long means a stuck source; 0 disables
    expected_input_rate_min: 0.0 # Hz, diagnostics WARN below it; 0: no bound
    expected_input_rate_max: 0.0 # Hz, diagnostics WARN above it; 0: no bound
    hardware_id: ""              # diagnostics hardware_id; "": lpv_model_server@<host name>
    input_batching: true         # under a flood, serve the newest input (all are counted and monitored)
    input_batch_over: 8          # ... a flood: more than this many inputs waiting (fewer: served in turn)
    qos_depth: 10                # input, response and diagnostics topics
    spin_mode: "wait"            # wait (no CPU when idle) or busy (polls: a whole core, lowest latency)
    # lpv/model is reliable, transient-local, keep-last 1 (a late subscriber gets the last model);
    # change it with qos_overrides./lpv/model.publisher.{reliability,durability,history,depth}, and the
    # inputs with qos_overrides./mach.subscription.{reliability,history,depth}.

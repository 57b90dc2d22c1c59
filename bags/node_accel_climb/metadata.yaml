rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 41094199281
  files:
  - duration:
      nanoseconds: 41094199281
    message_count: 4193
    path: node_accel_climb.mcap
    starting_time:
      nanoseconds_since_epoch: 1797602229532756316
  message_count: 4193
  relative_file_paths:
  - node_accel_climb.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1797602229532756316
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 4000
    topic_metadata:
      name: /mach
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: std_msgs/msg/Float64
      type_description_hash: 
        RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a
  - message_count: 74
    topic_metadata:
      name: /lpv/model
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: transient_local
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: lpv_msgs/msg/StateSpaceModel
      type_description_hash: 
        RIHS01_d61cf2763de2d96b3a9244dee9d127ffebf273b3f31649ced2ccf7731f9f5a19
  - message_count: 40
    topic_metadata:
      name: /lpv/wing_tip_response
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: lpv_msgs/msg/WingTipResponse
      type_description_hash: 
        RIHS01_1e2212f92dce72b7b113010bb13051a2b301e67dd8966ffc2ad90d073a6ed543
  - message_count: 78
    topic_metadata:
      name: /diagnostics
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: diagnostic_msgs/msg/DiagnosticArray
      type_description_hash: 
        RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e
  - message_count: 1
    topic_metadata:
      name: /lpv/grid_info
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: transient_local
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: lpv_msgs/msg/GridInfo
      type_description_hash: 
        RIHS01_ede5e1f6eb1543c53ced6d0e7cd8a36106e47d4b69a31692b4941fe46057c803
  version: 9

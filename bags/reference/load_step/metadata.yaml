rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    rig.description: "scenario: load_step\ntitle: Load step 0 -> 1.5 N m at 0.15 s,
      200 rad/s\nparameters:\n  speed: 200.0\n  load: 1.5\n  t_load: 0.15\n  duration:
      0.25\n  dt: 0.0001\n  seed: 0\n  machine: festo_emms_as_70\nduration: 0.25\n\
      dt: 0.0001\nseed: 0\nmachine:\n  machine: dc\n  parameters:\n    R: 6.71\n \
      \   L: 0.01344\n    Ke: 0.797841\n    Kt: 0.797841\n    J: 6.9e-05\n    B: 0.0045985\n\
      \    T_coulomb: 0.1\n    T_static: 0.12\n  name: festo_emms_as_70\n  description:
      FESTO EMMS-AS-70 DC servo, consistent set (Kt = Ke, matches no-load\n    speed
      and current)\n  rated:\n    T: 2.29\n    I: 2.87\n    V: 360.0\n    omega: 429.351\n\
      \  converter:\n    V_dc: 400.0\n    f_pwm: 10000.0\n    dead_time: 0.0\n   \
      \ V_device: 0.0\n  sensors:\n    encoder_cpr: 4096\n    adc_bits: 12\n    adc_range:
      20.0\n    current_noise: 0.01\n    current_offset: 0.0\n    current_gain: 1.0\n\
      \    speed_window: 0.001\n  load:\n    tau: 0.001\n    T_max: 5.0\nnodes:\n\
      \  plant:\n    package: drive_plant\n    executable: dc_plant\n    parameters:\n\
      \      dt: 0.0001\n      machine: festo_emms_as_70\n      machine_overrides:
      ''\n      seed: 0\n      use_protection: true\n      use_load: true\n  controller:\n\
      \    package: drive_control\n    executable: dc_controller\n    parameters:\n\
      \      dt: 0.0001\n      machine: festo_emms_as_70\n      machine_overrides:
      ''\n      controller: cascade\n      gains: '{}'\n      voltage_profile: ''\n\
      \      use_protection: true\n  scenario:\n    package: drive_rig\n    executable:
      scenario\n    parameters:\n      dt: 0.0001\n      speed_profile: '{\"kind\"\
      : \"ramp\", \"t0\": 0.0, \"t1\": 0.05, \"v0\": 0.0, \"v1\": 200.0}'\n      load_profile:
      '{\"kind\": \"step\", \"t0\": 0.15, \"before\": 0.0, \"after\": 1.5}'\n    \
      \  load_speed_gain: '{\"kind\": \"constant\", \"value\": 0.0}'\n  supervisor:\n\
      \    package: drive_protection\n    executable: supervisor\n    parameters:\n\
      \      dt: 0.0001\n      machine: festo_emms_as_70\n      machine_overrides:
      ''\n  load_torque_observer:\n    package: drive_estimators\n    executable:
      load_torque_observer\n    parameters:\n      dt: 0.0001\n      machine: festo_emms_as_70\n\
      \      machine_overrides: ''\nanalysis:\n  load_step:\n    t0: 0.15\n    load:
      1.5\n    speed: 200.0\nproject_version: 0.1.0\n"
    rig.namespace: /rig
    rig.recording: "lost_total: 0\ntopics:\n  /clock:\n    lost: 0\n    published:
      2501\n    written: 2501\n  /diagnostics:\n    lost: null\n    published: null\n\
      \    written: 50\n  /rig/control/current_reference:\n    lost: 0\n    published:
      2501\n    written: 2501\n  /rig/control/speed_reference:\n    lost: 0\n    published:
      2502\n    written: 2502\n  /rig/control/voltage_command:\n    lost: 0\n    published:
      2501\n    written: 2501\n  /rig/estimators/load_torque:\n    lost: 0\n    published:
      2501\n    written: 2501\n  /rig/load/torque_command:\n    lost: 0\n    published:
      2502\n    written: 2502\n  /rig/plant/phase_currents:\n    lost: 0\n    published:
      2501\n    written: 2501\n  /rig/plant/phase_voltages:\n    lost: 0\n    published:
      2501\n    written: 2501\n  /rig/plant/shaft:\n    lost: 0\n    published: 2501\n\
      \    written: 2501\n  /rig/protection/limits:\n    lost: 0\n    published: 2501\n\
      \    written: 2501\n  /rig/protection/status:\n    lost: 0\n    published: 3\n\
      \    written: 3\n"
  duration:
    nanoseconds: 250100000
  files:
  - duration:
      nanoseconds: 250100000
    message_count: 25066
    path: load_step.mcap
    starting_time:
      nanoseconds_since_epoch: 0
  message_count: 25066
  relative_file_paths:
  - load_step.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 1
    topic_metadata:
      name: /rig/experiment/description
      offered_qos_profiles: "- avoid_ros_namespace_conventions: false\n  deadline:
        {nsec: 0, sec: 0}\n  depth: 1\n  durability: 1\n  history: 1\n  lifespan:
        {nsec: 0, sec: 0}\n  liveliness: 1\n  liveliness_lease_duration: {nsec: 0,
        sec: 0}\n  reliability: 1"
      serialization_format: cdr
      type: std_msgs/msg/String
      type_description_hash: 
        RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
  - message_count: 2501
    topic_metadata:
      name: /rig/plant/phase_voltages
      offered_qos_profiles: "- avoid_ros_namespace_conventions: false\n  deadline:
        {nsec: 0, sec: 0}\n  depth: 10000\n  durability: 2\n  history: 1\n  lifespan:
        {nsec: 0, sec: 0}\n  liveliness: 1\n  liveliness_lease_duration: {nsec: 0,
        sec: 0}\n  reliability: 1"
      serialization_format: cdr
      type: geometry_msgs/msg/Vector3Stamped
      type_description_hash: 
        RIHS01_d4829622288cbb443886e7ea94ea5671a3b1be6bab4ad04224432a65f7d7887a
  - message_count: 2501
    topic_metadata:
      name: /rig/estimators/load_torque
      offered_qos_profiles: "- avoid_ros_namespace_conventions: false\n  deadline:
        {nsec: 0, sec: 0}\n  depth: 10000\n  durability: 2\n  history: 1\n  lifespan:
        {nsec: 0, sec: 0}\n  liveliness: 1\n  liveliness_lease_duration: {nsec: 0,
        sec: 0}\n  reliability: 1"
      serialization_format: cdr
      type: geometry_msgs/msg/WrenchStamped
      type_description_hash: 
        RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77
  - message_count: 2502
    topic_metadata:
      name: /rig/load/torque_command
      offered_qos_profiles: "- avoid_ros_namespace_conventions: false\n  deadline:
        {nsec: 0, sec: 0}\n  depth: 10000\n  durability: 2\n  history: 1\n  lifespan:
        {nsec: 0, sec: 0}\n  liveliness: 1\n  liveliness_lease_duration: {nsec: 0,
        sec: 0}\n  reliability: 1"
      serialization_format: cdr
      type: geometry_msgs/msg/WrenchStamped
      type_description_hash: 
        RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77
  - message_count: 2501
    topic_metadata:
      name: /clock
      offered_qos_profiles: "- avoid_ros_namespace_conventions: false\n  deadline:
        {nsec: 0, sec: 0}\n  depth: 10000\n  durability: 2\n  history: 1\n  lifespan:
        {nsec: 0, sec: 0}\n  liveliness: 1\n  liveliness_lease_duration: {nsec: 0,
        sec: 0}\n  reliability: 1"
      serialization_format: cdr
      type: rosgraph_msgs/msg/Clock
      type_description_hash: 
        RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
  - message_count: 2501
    topic_metadata:
      name: /rig/plant/shaft
      offered_qos_profiles: "- avoid_ros_namespace_conventions: false\n  deadline:
        {nsec: 0, sec: 0}\n  depth: 10000\n  durability: 2\n  history: 1\n  lifespan:
        {nsec: 0, sec: 0}\n  liveliness: 1\n  liveliness_lease_duration: {nsec: 0,
        sec: 0}\n  reliability: 1"
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 2501
    topic_metadata:
      name: /rig/plant/phase_currents
      offered_qos_profiles: "- avoid_ros_namespace_conventions: false\n  deadline:
        {nsec: 0, sec: 0}\n  depth: 10000\n  durability: 2\n  history: 1\n  lifespan:
        {nsec: 0, sec: 0}\n  liveliness: 1\n  liveliness_lease_duration: {nsec: 0,
        sec: 0}\n  reliability: 1"
      serialization_format: cdr
      type: geometry_msgs/msg/Vector3Stamped
      type_description_hash: 
        RIHS01_d4829622288cbb443886e7ea94ea5671a3b1be6bab4ad04224432a65f7d7887a
  - message_count: 2501
    topic_metadata:
      name: /rig/control/voltage_command
      offered_qos_profiles: "- avoid_ros_namespace_conventions: false\n  deadline:
        {nsec: 0, sec: 0}\n  depth: 10000\n  durability: 2\n  history: 1\n  lifespan:
        {nsec: 0, sec: 0}\n  liveliness: 1\n  liveliness_lease_duration: {nsec: 0,
        sec: 0}\n  reliability: 1"
      serialization_format: cdr
      type: geometry_msgs/msg/Vector3Stamped
      type_description_hash: 
        RIHS01_d4829622288cbb443886e7ea94ea5671a3b1be6bab4ad04224432a65f7d7887a
  - message_count: 2502
    topic_metadata:
      name: /rig/control/speed_reference
      offered_qos_profiles: "- avoid_ros_namespace_conventions: false\n  deadline:
        {nsec: 0, sec: 0}\n  depth: 10000\n  durability: 2\n  history: 1\n  lifespan:
        {nsec: 0, sec: 0}\n  liveliness: 1\n  liveliness_lease_duration: {nsec: 0,
        sec: 0}\n  reliability: 1"
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 2501
    topic_metadata:
      name: /rig/protection/limits
      offered_qos_profiles: "- avoid_ros_namespace_conventions: false\n  deadline:
        {nsec: 0, sec: 0}\n  depth: 10000\n  durability: 2\n  history: 1\n  lifespan:
        {nsec: 0, sec: 0}\n  liveliness: 1\n  liveliness_lease_duration: {nsec: 0,
        sec: 0}\n  reliability: 1"
      serialization_format: cdr
      type: geometry_msgs/msg/Vector3Stamped
      type_description_hash: 
        RIHS01_d4829622288cbb443886e7ea94ea5671a3b1be6bab4ad04224432a65f7d7887a
  - message_count: 3
    topic_metadata:
      name: /rig/protection/status
      offered_qos_profiles: "- avoid_ros_namespace_conventions: false\n  deadline:
        {nsec: 0, sec: 0}\n  depth: 10000\n  durability: 2\n  history: 1\n  lifespan:
        {nsec: 0, sec: 0}\n  liveliness: 1\n  liveliness_lease_duration: {nsec: 0,
        sec: 0}\n  reliability: 1"
      serialization_format: cdr
      type: diagnostic_msgs/msg/DiagnosticArray
      type_description_hash: 
        RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e
  - message_count: 2501
    topic_metadata:
      name: /rig/control/current_reference
      offered_qos_profiles: "- avoid_ros_namespace_conventions: false\n  deadline:
        {nsec: 0, sec: 0}\n  depth: 10000\n  durability: 2\n  history: 1\n  lifespan:
        {nsec: 0, sec: 0}\n  liveliness: 1\n  liveliness_lease_duration: {nsec: 0,
        sec: 0}\n  reliability: 1"
      serialization_format: cdr
      type: geometry_msgs/msg/Vector3Stamped
      type_description_hash: 
        RIHS01_d4829622288cbb443886e7ea94ea5671a3b1be6bab4ad04224432a65f7d7887a
  - message_count: 50
    topic_metadata:
      name: /diagnostics
      offered_qos_profiles: "- avoid_ros_namespace_conventions: false\n  deadline:
        {nsec: 0, sec: 0}\n  depth: 10000\n  durability: 2\n  history: 1\n  lifespan:
        {nsec: 0, sec: 0}\n  liveliness: 1\n  liveliness_lease_duration: {nsec: 0,
        sec: 0}\n  reliability: 1"
      serialization_format: cdr
      type: diagnostic_msgs/msg/DiagnosticArray
      type_description_hash: 
        RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e
  version: 8

rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 4954000000000
  files:
  - duration:
      nanoseconds: 4954000000000
    message_count: 13507
    path: lake_geneva_in.mcap
    starting_time:
      nanoseconds_since_epoch: 1403714736000000000
  message_count: 13507
  relative_file_paths:
  - lake_geneva_in.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1403714736000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 4811
    topic_metadata:
      name: /fix
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/NavSatFix
      type_description_hash: 
        RIHS01_62223ab3fe210a15976021da7afddc9e200dc9ec75231c1b6a557fc598a65404
  - message_count: 4332
    topic_metadata:
      name: /vel
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/TwistStamped
      type_description_hash: 
        RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64
  - message_count: 4364
    topic_metadata:
      name: /heading/reference
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Imu
      type_description_hash: 
        RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
  version: 9

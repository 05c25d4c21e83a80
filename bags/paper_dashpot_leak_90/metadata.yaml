rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 74990000000
  files:
  - duration:
      nanoseconds: 74990000000
    message_count: 22503
    path: paper_dashpot_leak_90.mcap
    starting_time:
      nanoseconds_since_epoch: 1765000000000000000
  message_count: 22503
  relative_file_paths:
  - paper_dashpot_leak_90.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1765000000000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 7500
    topic_metadata:
      name: /pantograph/accel/frame
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Imu
      type_description_hash: 
        RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
  - message_count: 7500
    topic_metadata:
      name: /pantograph/accel/head
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Imu
      type_description_hash: 
        RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
  - message_count: 7500
    topic_metadata:
      name: /shaker_controller/commands
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64MultiArray
      type_description_hash: 
        RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
  - message_count: 3
    topic_metadata:
      name: /pantomon/test_events
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/String
      type_description_hash: 
        RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
  version: 9

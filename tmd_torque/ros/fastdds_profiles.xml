<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS profile of every tmd_torque node process (tmd_torque/ros/node_main.py,
     use_project_dds_profiles). Only the two settings rmw_fastrtps takes from XML
     under RMW_FASTRTPS_USE_QOS_FROM_XML=1 are set; every ROS QoS (reliability, durability,
     depth) still comes from the code.
     - historyMemoryPolicy DYNAMIC: a received sample's buffer is allocated for it and freed
       once taken. rmw_fastrtps's default, PREALLOCATED_WITH_REALLOC, keeps each history's
       largest buffer for good: one oversized request (a 400 MB grid, rejected by the node)
       kept 381 MB in torque_predictor (bench/bench_predictor_memory.py).
     - publishMode SYNCHRONOUS: Jazzy rmw_fastrtps's default, kept. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="tmd_torque_default_writer" is_default_profile="true">
    <qos>
      <publishMode>
        <kind>SYNCHRONOUS</kind>
      </publishMode>
    </qos>
    <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
  </data_writer>
  <data_reader profile_name="tmd_torque_default_reader" is_default_profile="true">
    <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
  </data_reader>
</profiles>

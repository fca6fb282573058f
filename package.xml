<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>infopath_ros</name>
  <version>0.1.0</version>
  <description>
    Informative paths for persistent sensing with teams of quadrotors: adaptive coverage
    control of closed paths, speed-profile linear programs, collision and deadlock
    avoidance, a PX4-style MAVLink bridge and simulated quadrotor, MCAP record and replay.
  </description>
  <maintainer email="infopath_ros@example.org">The infopath_ros authors</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- osqp, pymavlink, mcap, mcap-ros2-support and foxglove-sdk come from pip (setup.py
       lists them). -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

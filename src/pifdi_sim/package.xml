<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pifdi_sim</name>
  <version>0.1.0</version>
  <description>6-DOF multirotor simulator (RK4, rotor lag, Dryden turbulence, discrete gusts,
    fault injection, sensors, flight controller), the Case 1 runner, figures and the
    orchestrator for the pifdi node graph.</description>
  <maintainer email="pifdi@example.org">pifdi developers</maintainer>
  <license>Apache-2.0</license>

  <!-- every package the code imports (grep '^\s*(from|import) ' pifdi_sim/) -->
  <exec_depend>pifdi_estimators</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>pifdi_msgs</exec_depend>
  <!-- sim_config_dir(): share/pifdi_sim/config through the ament index -->
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- rosbags (bag writing/reading, pifdi-replay, pifdi-bag-player) has no rosdep key:
       install it with pip (pip install rosbags), see docs/colcon.md -->
  <!-- pifdi-import reads autopilot logs with pymavlink (ArduPilot DataFlash) and pyulog (PX4
       ULog); neither has a rosdep key: pip install pymavlink pyulog (versions in requirements.txt) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pifdi_estimators</name>
  <version>0.1.0</version>
  <description>Physics-informed thrust-fault detection and isolation (PI-FDI) for multirotors:
    airframe model and mixer, wind EKF, disturbance observer, fault isolation and detection
    (plain numpy core) and their ROS 2 nodes.</description>
  <maintainer email="pifdi@example.org">pifdi developers</maintainer>
  <license>Apache-2.0</license>

  <!-- every package the code imports (grep '^\s*(from|import) ' pifdi_estimators/) -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>pifdi_msgs</exec_depend>
  <!-- config_dir(): share/pifdi_estimators/config through the ament index -->
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- filterpy is not packaged by Debian/Ubuntu: rosdep installs it with pip -->
  <exec_depend>python3-filterpy-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>sim_bridge</name>
  <version>0.1.0</version>
  <description>The world of the emulated odd chain: a pure numpy physics engine (no ROS import)
    and the thin bridge node that plays it to the vertex nodes over DDS.</description>
  <maintainer email="oddchain@example.invalid">oddchain</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>oddchain_msgs</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

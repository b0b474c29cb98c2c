<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>oddchain_nodes</name>
  <version>0.1.0</version>
  <description>Vertex controller node, launcher, scenarios and the oddchain command line.</description>
  <maintainer email="oddchain@example.invalid">oddchain</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>oddchain_msgs</exec_depend>
  <exec_depend>sim_bridge</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

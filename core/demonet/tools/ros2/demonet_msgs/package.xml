<?xml version="1.0"?>
<package format="3">
  <name>demonet_msgs</name>
  <version>0.1.0</version>
  <description>demonet's messages in ROS 2: the learned Petri net and its marking (demonet record --profile ros2)</description>
  <maintainer email="demonet@localhost">demonet</maintainer>
  <license>the license of demonet</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>std_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>
  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>

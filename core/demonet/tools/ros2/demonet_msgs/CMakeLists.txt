# demonet_msgs: build in a ROS 2 workspace (colcon build) so that `ros2 bag play` can publish the
# /demonet/<cell>/net and /demonet/<cell>/net/marking topics of a `demonet record --profile ros2` file.
cmake_minimum_required(VERSION 3.8)
project(demonet_msgs)
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Arc.msg" "msg/Marking.msg" "msg/Net.msg" "msg/Place.msg" "msg/Token.msg" "msg/Transition.msg"
  DEPENDENCIES std_msgs)
ament_package()

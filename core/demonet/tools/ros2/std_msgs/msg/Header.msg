# std_msgs/msg/Header (ROS 2)
builtin_interfaces/Time stamp
string frame_id

# std_msgs/msg/String (ROS 2)
string data

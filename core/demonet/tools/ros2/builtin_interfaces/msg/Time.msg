# builtin_interfaces/msg/Time (ROS 2)
int32 sec
uint32 nanosec

# sensor_msgs/msg/CompressedImage (ROS 2)
std_msgs/Header header
string format
uint8[] data

# foxglove_msgs/msg/Point2
float64 x
float64 y

# demonet_msgs/msg/Arc
# An arc between a transition and a place, with its weight

string place
int32 weight

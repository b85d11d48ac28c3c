# demonet_msgs/msg/Transition
# A transition of the net: a motion seen in a demonstration

string id
# The motion's kind (its cluster of similar motions)
string kind
string label
demonet_msgs/Arc[] inputs
demonet_msgs/Arc[] outputs
# The objects the motion moves
string[] moved

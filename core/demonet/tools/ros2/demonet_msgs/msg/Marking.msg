# demonet_msgs/msg/Marking
# The net's marking as the cell sees it: from the blocks the vision tracks, or what a robot sees after a step

std_msgs/Header header

# The revision of the net the marking is of
int64 revision

# Every place holding tokens
demonet_msgs/Token[] tokens

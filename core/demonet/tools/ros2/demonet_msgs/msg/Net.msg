# demonet_msgs/msg/Net
# The learned Petri net as it stands (demonet's NetMsg on demonet/<cell>/net)

std_msgs/Header header

# Grows by one at every change the learner makes
int64 revision

demonet_msgs/Place[] places
demonet_msgs/Transition[] transitions

# The tokens of the first demonstration's start (places without tokens left out)
demonet_msgs/Token[] initial_marking

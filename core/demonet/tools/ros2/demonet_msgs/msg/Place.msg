# demonet_msgs/msg/Place
# A place of the net: an object's state (a location and the relation to other objects)

string id
string location
# none, above (something is above it), below (it is on something) or both
string relation
# What the place means, in words ("red block at L, on blue")
string meaning

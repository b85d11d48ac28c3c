# demonet_msgs/msg/Token
# The tokens one place holds

string place
int32 tokens

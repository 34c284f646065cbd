# The blocks a follower's camera reported for one frame.
std_msgs/Header header
uint32 frame
Block[] blocks

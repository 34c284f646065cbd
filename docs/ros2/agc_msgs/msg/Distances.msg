# Centre-to-centre distances (the paper's Figures 7-9): pairs[i] is distances_m[i].
std_msgs/Header header
string[] pairs
float64[] distances_m

# An event of the run (events.json): waypoint reached, target lost, collision, ...
std_msgs/Header header
string event
string detail_json

# One MAVLink message between the ground station and the drone (the station's tlog).
std_msgs/Header header
string direction
string name
uint32 msg_id
uint8 sysid
uint8 compid
string fields_json
uint8[] raw

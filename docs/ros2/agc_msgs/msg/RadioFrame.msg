# One IEEE 802.15.4 frame on the air (as in air.pcap): MAC fields, the application message it
# carries (fields_json), and the raw PSDU with its FCS. Absent addresses are -1.
std_msgs/Header header
uint16 length
string frame_type
uint8 seq
int32 dest_pan
int32 dest
int32 src
bool ack_request
string message
bool authenticated
uint8 key_id
uint16 sender
uint32 counter
string fields_json
string error
uint8[] psdu

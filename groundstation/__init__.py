"""The ground station: drone video, robot detection, pinhole model, waypoints, (d, alpha) at
50 Hz over the radio, the drone held over the leader over MAVLink, the operator's UI."""

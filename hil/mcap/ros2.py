"""The ``ros2`` profile: the same channels as ROS 2 messages (CDR), written with
``mcap-ros2-support``'s writer, so ``ros2 bag info run.mcap`` and ``ros2 bag play run.mcap``
take the file (they refuse protobuf channels).

ROS 2's own types where one fits (``geometry_msgs/PoseStamped``, ``tf2_msgs/TFMessage``,
``sensor_msgs/CompressedImage`` and ``CameraInfo``, ``visualization_msgs/MarkerArray``,
``rcl_interfaces/Log`` on ``/rosout``), as ROS 2 Jazzy defines them (``ros2_types.py``); the
rest in a small package, ``agc_msgs`` (``AGC_MSGS`` below; ``docs/ros2/agc_msgs`` is the same
as a colcon package, written by ``python -m agc.hil.mcap.ros2 DIR``: build it in a workspace
and ``ros2 bag play`` publishes those topics too; without it, it plays the standard ones).
Fields that vary by message (a radio message's, a MAVLink message's) travel as JSON text.
Not thread-safe: one thread writes (the world's).
"""

from __future__ import annotations

import json
import math
import re
import sys
from collections.abc import Sequence
from pathlib import Path

from mcap_ros2.writer import Writer

from agc.hil.mcap import topics
from agc.hil.mcap.model import SEC_NS, CameraModel, Pose, Transform
from agc.hil.mcap.ros2_types import STANDARD

AGC_MSGS = {
    "agc_msgs/msg/Telemetry": """\
# One telemetry frame a robot put on the air (link/messages.py), as a perfect monitor heard it.
# Followers fill z, theta, K and the formation; the leader sends NaN there.
std_msgs/Header header
string robot
uint8 robot_id
uint16 seq
uint32 t_ms
uint8 state
string[] states
uint16 waypoint_id
float32 x_m
float32 y_m
float32 heading_rad
float32 u_mps
float32 r_radps
float32 z_m
float32 theta_rad
float32 gain_k_per_s
float32 z0_m
float32 theta0_rad
uint16 overruns
uint16 missed_periods
uint16 rejected_bad_tag
uint16 rejected_replay
uint16 rejected_unknown_sender
uint16 rejected_malformed""",
    "agc_msgs/msg/Formation": """\
# A follower's formation state from its telemetry (eqs. 17-19): range and bearing to the
# leader, their set-points, the errors, the gain.
std_msgs/Header header
string robot
float64 z_m
float64 theta_rad
float64 z0_m
float64 theta0_rad
float64 z_error_m
float64 theta_error_rad
float64 gain_k_per_s
bool target_lost""",
    "agc_msgs/msg/Distances": """\
# Centre-to-centre distances (the paper's Figures 7-9): pairs[i] is distances_m[i].
std_msgs/Header header
string[] pairs
float64[] distances_m""",
    "agc_msgs/msg/Block": """\
# One colour block a Pixy2 reported (its getBlocks answer).
uint8 signature
uint16 x_px
uint16 y_px
uint16 width_px
uint16 height_px
int16 angle_deg
uint8 index
uint8 age""",
    "agc_msgs/msg/Blocks": """\
# The blocks a follower's camera reported for one frame.
std_msgs/Header header
uint32 frame
agc_msgs/Block[] blocks""",
    "agc_msgs/msg/RadioFrame": """\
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
uint8[] psdu""",
    "agc_msgs/msg/Mavlink": """\
# One MAVLink message between the ground station and the drone (the station's tlog).
std_msgs/Header header
string direction
string name
uint32 msg_id
uint8 sysid
uint8 compid
string fields_json
uint8[] raw""",
    "agc_msgs/msg/Event": """\
# An event of the run (events.json): waypoint reached, target lost, collision, ...
std_msgs/Header header
string event
string detail_json""",
}
DEFINITIONS = STANDARD | AGC_MSGS
SEPARATOR = "=" * 80 + "\n"
LEVELS = {"debug": 10, "info": 20, "warning": 30, "error": 40}
_FIELD_TYPE = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*/[A-Za-z0-9_]+)(\[\d*\])?\s")


def _full(ref: str, package: str) -> str:
    pkg, name = ref.split("/") if "/" in ref else (package, ref)
    return f"{pkg}/msg/{name}"


def schema_text(type_name: str) -> str:
    """``type_name``'s ``ros2msg`` schema: its definition, then each type it uses (depth
    first, once each) after a separator and ``MSG: pkg/Name``, as ``ros2 bag`` writes them."""
    seen, order = {type_name}, []

    def visit(name: str) -> None:
        for line in DEFINITIONS[name].splitlines():
            m = _FIELD_TYPE.match(line.strip())
            if m:
                dep = _full(m.group(1), name.split("/")[0])
                if dep not in seen:
                    seen.add(dep)
                    order.append(dep)
                    visit(dep)

    visit(type_name)
    text = DEFINITIONS[type_name] + "\n"
    for dep in order:
        pkg, _, name = dep.split("/")
        text += f"{SEPARATOR}MSG: {pkg}/{name}\n{DEFINITIONS[dep]}\n"
    return text


def _header(t_ns: int, frame: str = "") -> dict:
    return {"stamp": {"sec": t_ns // SEC_NS, "nanosec": t_ns % SEC_NS}, "frame_id": frame}


def _nan(v) -> float:
    return math.nan if v is None else float(v)


def _opt(v) -> int:
    return -1 if v is None else int(v)


class Ros2Sink:
    def __init__(self, path: Path) -> None:
        self._file = path.open("wb")
        self._writer = Writer(self._file)
        self._schemas: dict[str, object] = {}

    def _write(self, topic: str, type_name: str, msg: dict, t_ns: int) -> None:
        schema = self._schemas.get(type_name)
        if schema is None:
            schema = self._schemas[type_name] = self._writer.register_msgdef(
                type_name, schema_text(type_name))
        self._writer.write_message(topic, schema, msg, log_time=t_ns, publish_time=t_ns)

    def scene(self, t_ns: int, obstacles, waypoints, obstacle_height_m: float) -> None:
        markers, head = [], _header(t_ns, "site")
        for i, ob in enumerate(obstacles):
            markers.append({"header": head, "ns": "obstacles", "id": i + 1, "type": 1,
                            "pose": _pose((ob.x_min_m + ob.x_max_m) / 2,
                                          (ob.y_min_m + ob.y_max_m) / 2,
                                          obstacle_height_m / 2, (0.0, 0.0, 0.0, 1.0)),
                            "scale": {"x": ob.x_max_m - ob.x_min_m, "y": ob.y_max_m - ob.y_min_m,
                                      "z": obstacle_height_m},
                            "color": {"r": 0.45, "g": 0.45, "b": 0.5, "a": 0.9}})
        for i, (x, y) in enumerate(waypoints):
            markers.append({"header": head, "ns": "waypoints", "id": i + 1, "type": 2,
                            "pose": _pose(x, y, 0.05, (0.0, 0.0, 0.0, 1.0)),
                            "scale": {"x": 0.2, "y": 0.2, "z": 0.1},
                            "color": {"r": 1.0, "g": 0.8, "b": 0.1, "a": 1.0},
                            "text": f"waypoint {i + 1}"})
        self._write(topics.SITE, "visualization_msgs/msg/MarkerArray", {"markers": markers},
                    t_ns)

    def transforms(self, t_ns: int, tfs: Sequence[Transform]) -> None:
        self._write(topics.TF, "tf2_msgs/msg/TFMessage", {"transforms": [
            {"header": _header(t_ns, t.parent), "child_frame_id": t.child,
             "transform": {"translation": {"x": t.x_m, "y": t.y_m, "z": t.z_m},
                           "rotation": dict(zip("xyzw", t.q, strict=True))}}
            for t in tfs]}, t_ns)

    def pose(self, t_ns: int, p: Pose) -> None:
        self._write(topics.pose(p.name), "geometry_msgs/msg/PoseStamped",
                    {"header": _header(t_ns, "site"),
                     "pose": _pose(p.x_m, p.y_m, p.z_m, p.quaternion())}, t_ns)

    def distances(self, t_ns: int, pairs: dict[str, float]) -> None:
        self._write(topics.DISTANCES, "agc_msgs/msg/Distances",
                    {"header": _header(t_ns), "pairs": list(pairs),
                     "distances_m": list(pairs.values())}, t_ns)

    def image(self, t_ns: int, cam: str, jpeg: bytes, model: CameraModel) -> None:
        m, head = model, _header(t_ns, model.frame)
        self._write(topics.image(cam), "sensor_msgs/msg/CompressedImage",
                    {"header": head, "format": "jpeg", "data": jpeg}, t_ns)
        self._write(topics.calibration(cam), "sensor_msgs/msg/CameraInfo", {
            "header": head, "height": m.height_px, "width": m.width_px,
            "distortion_model": "plumb_bob", "d": list(m.distortion) or [0.0] * 5,
            "k": [m.fx_px, 0.0, m.cx_px, 0.0, m.fy_px, m.cy_px, 0.0, 0.0, 1.0],
            "r": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            "p": [m.fx_px, 0.0, m.cx_px, 0.0, 0.0, m.fy_px, m.cy_px, 0.0, 0.0, 0.0, 1.0, 0.0]},
            t_ns)

    def blocks(self, t_ns: int, robot: str, frame: int, blocks: list) -> None:
        self._write(topics.blocks(robot), "agc_msgs/msg/Blocks", {
            "header": _header(t_ns, topics.camera(robot)), "frame": frame,
            "blocks": [{"signature": b.signature, "x_px": b.x, "y_px": b.y, "width_px": b.width,
                        "height_px": b.height, "angle_deg": b.angle, "index": b.index,
                        "age": b.age} for b in blocks]}, t_ns)

    def annotations(self, t_ns: int, robot: str, blocks: list) -> None:
        """No ROS 2 type for image overlays: the blocks topic has them."""

    def telemetry(self, t_ns: int, robot: str, fields: dict) -> None:
        msg = {k: (_nan(v) if k.endswith(("_m", "_rad", "_mps", "_radps", "_per_s")) else v)
               for k, v in fields.items()}
        self._write(topics.telemetry(robot), "agc_msgs/msg/Telemetry",
                    msg | {"header": _header(t_ns, topics.ros_name(robot)), "robot": robot},
                    t_ns)

    def formation(self, t_ns: int, robot: str, fields: dict) -> None:
        msg = {k: (v if k == "target_lost" else _nan(v)) for k, v in fields.items()}
        self._write(topics.formation(robot), "agc_msgs/msg/Formation",
                    msg | {"header": _header(t_ns), "robot": robot}, t_ns)

    def radio(self, t_ns: int, f: dict) -> None:
        import base64

        self._write(topics.RADIO, "agc_msgs/msg/RadioFrame", {
            "header": _header(t_ns), "length": f["length"],
            "frame_type": f.get("frame_type", ""), "seq": f.get("seq", 0),
            "dest_pan": _opt(f.get("dest_pan")), "dest": _opt(f.get("dest")),
            "src": _opt(f.get("src")), "ack_request": bool(f.get("ack_request")),
            "message": f.get("message", ""), "authenticated": bool(f.get("authenticated")),
            "key_id": f.get("key_id", 0), "sender": f.get("sender", 0),
            "counter": f.get("counter", 0),
            "fields_json": json.dumps(f["fields"]) if "fields" in f else "",
            "error": f.get("error") or f.get("message_error") or "",
            "psdu": base64.b64decode(f["psdu"])}, t_ns)

    def mavlink(self, t_ns: int, direction: str, f: dict) -> None:
        import base64

        self._write(topics.mavlink(direction), "agc_msgs/msg/Mavlink", {
            "header": _header(t_ns), "direction": direction, "name": f["name"],
            "msg_id": f["msg_id"], "sysid": f["sysid"], "compid": f["compid"],
            "fields_json": json.dumps(f["fields"]), "raw": base64.b64decode(f["raw"])}, t_ns)

    def event(self, t_ns: int, detail: dict) -> None:
        rest = {k: v for k, v in detail.items() if k != "event"}
        self._write(topics.EVENTS, "agc_msgs/msg/Event", {
            "header": _header(t_ns), "event": detail.get("event", ""),
            "detail_json": json.dumps(rest)}, t_ns)

    def log(self, t_ns: int, process: str, level: str, text: str) -> None:
        self._write(topics.ROSOUT, "rcl_interfaces/msg/Log", {
            "stamp": {"sec": t_ns // SEC_NS, "nanosec": t_ns % SEC_NS},
            "level": LEVELS.get(level, 20), "name": process, "msg": text, "file": "",
            "function": "", "line": 0}, t_ns)

    def close(self) -> None:
        if not self._file.closed:
            self._writer.finish()
            self._file.close()


def _pose(x: float, y: float, z: float, q) -> dict:
    return {"position": {"x": x, "y": y, "z": z}, "orientation": dict(zip("xyzw", q,
                                                                            strict=True))}


PACKAGE_XML = """\
<?xml version="1.0"?>
<package format="3">
  <name>agc_msgs</name>
  <version>0.1.0</version>
  <description>Messages of agc's ROS 2 recordings (agc-hil run --mcap-profile ros2).</description>
  <maintainer email="agc@example.invalid">agc</maintainer>
  <license>MIT</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>std_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>
  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
"""


def package_files() -> dict[str, str]:
    """The ``agc_msgs`` colcon package: relative path -> text."""
    names = [t.split("/")[-1] for t in AGC_MSGS]
    cmake = ("cmake_minimum_required(VERSION 3.8)\nproject(agc_msgs)\n"
             "find_package(ament_cmake REQUIRED)\nfind_package(rosidl_default_generators "
             "REQUIRED)\nfind_package(std_msgs REQUIRED)\n"
             "rosidl_generate_interfaces(${PROJECT_NAME}\n"
             + "".join(f'  "msg/{n}.msg"\n' for n in names)
             + "  DEPENDENCIES std_msgs\n)\nament_package()\n")
    out = {"package.xml": PACKAGE_XML, "CMakeLists.txt": cmake}
    for t, text in AGC_MSGS.items():
        out[f"msg/{t.split('/')[-1]}.msg"] = text.replace("agc_msgs/Block", "Block") + "\n"
    return out


def write_package(folder: Path) -> None:
    for rel, text in package_files().items():
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        (folder / rel).write_text(text)


if __name__ == "__main__":
    write_package(Path(sys.argv[1] if len(sys.argv) > 1 else "docs/ros2/agc_msgs"))

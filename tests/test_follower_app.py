"""The follower app in one process: real task table, drivers and logic; a fake Pixy2 that
sees the leader's marker from the follower's true pose and pan angle, a fake motor board that
moves the follower as a kinematic unicycle, all on one fake clock."""

import math

import pytest

from agc.firmware.control.vision import CameraModel, servo_angle_rad
from agc.firmware.drivers.pixy2 import PixyCamera
from agc.firmware.drivers.pixy2_codec import Block
from agc.firmware.drivers.roboclaw import MotorBoard
from agc.firmware.follower.app import FollowerApp
from agc.firmware.follower.logic import FollowerInputs
from agc.firmware.params import parse
from agc.firmware.robot import Log, RobotIO
from agc.firmware.scheduler import Scheduler
from agc.link.messages import FormationCommand, RobotState, StopCommand
from tests.fakes import FakePixy, FakeRoboClaw, port_for

CONFIG = """
[robot]
role = "follower"
robot_id = 1
"""


class World:
    """A leader point moving straight and a unicycle follower driven by the motor board."""

    def __init__(self, params, board: FakeRoboClaw, pixy: FakePixy, leader_speed_mps: float):
        self.p, self.board, self.pixy = params, board, pixy
        f = params.follower
        self.cam = CameraModel(316, 208, f.camera_hfov_rad, f.marker_diameter_m)
        self.leader = [1.0, 0.0]
        self.v = leader_speed_mps
        self.pose = [0.0, -0.5, 0.0]
        self.counts = [0.0, 0.0]
        self.t = 0.0
        self.visible = True
        self.distances = []

    def now_s(self):
        return self.t

    def bind_ports(self, ports):
        pass

    def sleep_until(self, deadline_s):
        dt = max(0.0, deadline_s - self.t)
        m = self.p.motors
        vl, vr = (c * m.metres_per_count for c in self.board.speeds)
        u, r = (vl + vr) / 2, (vr - vl) / m.track_m
        x, y, h = self.pose
        self.pose = [x + u * math.cos(h) * dt, y + u * math.sin(h) * dt, h + r * dt]
        self.counts = [self.counts[0] + self.board.speeds[0] * dt,
                       self.counts[1] + self.board.speeds[1] * dt]
        self.board.encoders = tuple(round(c) for c in self.counts)
        self.leader[0] += self.v * dt
        self.t = max(self.t, deadline_s)
        self.distances.append(math.dist(self.leader, self.pose[:2]))
        self._render()

    def _render(self):
        x, y, h = self.pose
        ell = self.p.follower.camera_offset_l_m
        cx, cy = x + ell * math.cos(h), y + ell * math.sin(h)
        z = math.dist((cx, cy), self.leader)
        pan = servo_angle_rad(self.pixy.servos[0])
        off = math.atan2(self.leader[1] - cy, self.leader[0] - cx) - h - pan
        f = self.cam.focal_px
        x_px = 158 - f * math.tan(off)
        width = f * self.cam.marker_diameter_m / z
        seen = self.visible and abs(off) < self.cam.hfov_rad / 2
        self.pixy.blocks = [Block(1, round(x_px), 104, max(1, round(width)),
                                  max(1, round(width)))] if seen else []


def io_sink():
    import io

    return io.StringIO()


@pytest.fixture
def rig():
    params = parse(CONFIG)
    board, pixy = FakeRoboClaw(), FakePixy()
    io = RobotIO(params, MotorBoard(port_for(board)), None)
    io.boot()
    app = FollowerApp(params, io, PixyCamera(port_for(pixy)), Log("follower", io_sink()))
    app.boot()
    world = World(params, board, pixy, leader_speed_mps=0.2)
    sched = Scheduler(world, app.tasks(), params.scheduler.rate_hz)
    app.scheduler = sched
    return params, world, app, sched


def test_follower_keeps_the_formation_behind_a_straight_leader(rig):
    params, world, app, sched = rig
    for _ in range(6000):  # 60 s
        sched.run_tick()
    s = app.state
    assert s.state == RobotState.MOVING
    # the gain law regulates the forecast z towards z0* = 0.82 m
    assert s.z_m == pytest.approx(0.82, abs=0.03)
    assert params.follower.gain_k_min_per_s <= s.gain_k_per_s <= params.follower.gain_k_max_per_s
    lateral = s.z_m * math.sin(s.theta_rad)
    assert lateral == pytest.approx(s.z0_m * math.sin(s.theta0_rad), abs=0.03)
    ell, th0 = 0.18, math.pi / 6
    rest = math.sqrt(ell**2 + 0.82**2 + 2 * ell * 0.82 * math.cos(th0))
    assert sum(world.distances[-1000:]) / 1000 == pytest.approx(rest, abs=0.03)


def test_target_lost_stops_and_sweeps_then_reacquires(rig):
    params, world, app, sched = rig
    for _ in range(1000):
        sched.run_tick()
    world.visible = False
    servo_positions = set()
    for _ in range(300):
        sched.run_tick()
        servo_positions.add(world.pixy.servos[0])
    assert app.state.state == RobotState.TARGET_LOST
    assert world.board.speeds == (0, 0)
    assert len(servo_positions) > 50  # the pan sweeps
    world.visible = True
    for _ in range(1500):
        sched.run_tick()
    assert app.state.state == RobotState.MOVING


def test_formation_command_changes_the_slot(rig):
    params, world, app, sched = rig
    commands = (FormationCommand(1, 0, 1, 1.0, -0.4), FormationCommand(2, 0, 2, 0.9, 0.1))
    app.controller.step(app.state, FollowerInputs(0.0, 0.01, None, commands))
    assert (app.state.z0_m, app.state.theta0_rad) == (1.0, -0.4)
    assert app.state.formation_updates == 1


def test_emergency_stop_holds_the_wheels_while_the_camera_tracks(rig):
    params, world, app, sched = rig
    for _ in range(1000):
        sched.run_tick()
    assert world.board.speeds != (0, 0)
    app.controller.step(app.state, FollowerInputs(10.0, 0.01, None, (),
                                                  (StopCommand(1, 0, 1),)))
    for _ in range(200):
        sched.run_tick()
    assert app.state.state == RobotState.EMERGENCY_STOP and world.board.speeds == (0, 0)
    assert app.state.z_m == app.state.z_m  # still measured (not NaN): the camera tracks
    app.controller.step(app.state, FollowerInputs(12.0, 0.01, None, (),
                                                  (StopCommand(2, 0, 0),)))
    for _ in range(200):
        sched.run_tick()
    assert app.state.state == RobotState.MOVING

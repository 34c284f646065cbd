"""The follower's control step, pure: camera blocks in, wheel speeds, pan and state out.

Per tick with a new frame: the largest blob of the leader's signature -> range z and bearing
theta (pinhole model and pan angle) -> pan servo steps towards it -> DES on z and theta
(eqs. 11-16) -> gain K by eq. (19) on the m-step forecast (15) -> eq. (17) (or its
exact-linearising variant), saturated. Without a new frame (camera busy) the last command
holds. With no blob for ``target_lost_s``, or theta beyond the pan limits, the target is
lost: the robot stops, the pan sweeps, and the DES restarts on reacquisition.

Where to look: at boot the camera points where the leader is when the follower is in its
slot (pan = theta0), and a sweep starts towards theta0's side; after a loss it starts
towards the side where the leader was last seen (it left the field of view there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from agc.firmware.control.des import DoubleExponentialSmoother
from agc.firmware.control.laws import GainTuning, Limits, follower_law
from agc.firmware.control.vision import CameraModel, PanTracker
from agc.firmware.drivers.pixy2_codec import Block
from agc.firmware.params import FollowerSection
from agc.link.messages import FormationCommand, RobotState, StopCommand


@dataclass
class FollowerState:
    des_z: DoubleExponentialSmoother
    des_theta: DoubleExponentialSmoother
    gain_k_per_s: float
    z0_m: float
    theta0_rad: float
    pan_rad: float = 0.0
    sweep_direction: int = 1
    last_seen_s: float | None = None
    last_bearing_rad: float | None = None
    """The leader's bearing when last seen (unsmoothed), for where to sweep after a loss."""
    z_m: float = math.nan
    theta_rad: float = math.nan
    u_mps: float = 0.0
    r_radps: float = 0.0
    state: RobotState = RobotState.TARGET_LOST
    lost_samples: int = 0
    formation_updates: int = 0
    emergency_stopped: bool = False


@dataclass(frozen=True)
class FollowerInputs:
    now_s: float
    dt_s: float
    blocks: tuple[Block, ...] | None
    """None: no new frame this tick (camera busy or not answering)."""
    formation: tuple[FormationCommand, ...] = ()
    stops: tuple[StopCommand, ...] = ()


class FollowerController:
    """The follower's fixed parts (camera model, tracker, gain law, limits) and its step."""

    def __init__(self, p: FollowerSection, image_width_px: int, image_height_px: int,
                 robot_id: int) -> None:
        self.p = p
        self.robot_id = robot_id
        self.camera = CameraModel(image_width_px, image_height_px, p.camera_hfov_rad,
                                  p.marker_diameter_m)
        self.tracker = PanTracker(p.pan_gain, p.pan_limit_rad, p.sweep_rate_radps)
        self.tuning = GainTuning(p.beta_per_s2, p.z0_star_m, p.gain_k_min_per_s,
                                 p.gain_k_max_per_s)
        self.limits = Limits(p.u_max_mps, p.r_max_radps)

    def new_state(self) -> FollowerState:
        p = self.p
        return FollowerState(DoubleExponentialSmoother(p.des_gamma_z, p.des_lambda_z),
                             DoubleExponentialSmoother(p.des_gamma_theta, p.des_lambda_theta),
                             p.gain_k_initial_per_s, p.z0_m, p.theta0_rad,
                             pan_rad=self.tracker.clamp(p.theta0_rad),
                             sweep_direction=-1 if p.theta0_rad < 0 else 1)

    def step(self, s: FollowerState, inputs: FollowerInputs) -> tuple[float, float]:
        for cmd in inputs.formation:
            if cmd.robot_id == self.robot_id:
                s.z0_m, s.theta0_rad = cmd.z0_m, cmd.theta0_rad
                s.formation_updates += 1
        for stop in inputs.stops:
            s.emergency_stopped = bool(stop.engaged)
        if inputs.blocks is not None:
            self._measure(s, inputs)
        lost = s.last_seen_s is None or inputs.now_s - s.last_seen_s > self.p.target_lost_s
        if lost:
            if s.state != RobotState.TARGET_LOST and s.last_bearing_rad is not None:
                # just lost: it left the view on the side it was last seen on
                s.sweep_direction = 1 if s.last_bearing_rad >= s.pan_rad else -1
            s.lost_samples += 1
            s.des_z.reset()
            s.des_theta.reset()
            s.u_mps = s.r_radps = 0.0
            s.pan_rad, s.sweep_direction = self.tracker.sweep(s.pan_rad, s.sweep_direction,
                                                              inputs.dt_s)
            s.state = RobotState.TARGET_LOST
        else:
            s.state = RobotState.MOVING if (s.u_mps or s.r_radps) else RobotState.NONE
        if s.emergency_stopped:  # the camera keeps tracking; the wheels stay still
            s.u_mps = s.r_radps = 0.0
            s.state = RobotState.EMERGENCY_STOP
        return s.u_mps, s.r_radps

    def _measure(self, s: FollowerState, inputs: FollowerInputs) -> None:
        ours = [b for b in inputs.blocks or () if b.signature == self.p.marker_signature]
        if not ours:
            return
        blob = max(ours, key=lambda b: b.width * b.height)
        z, theta = self.camera.range_bearing(blob.x, blob.width, s.pan_rad)
        if abs(theta) > self.p.pan_limit_rad:
            return
        # eq. (19) integrates over the sampling period: the time since the last frame, which
        # is longer than the control period when the camera's frame rate is lower
        te_s = inputs.dt_s if s.last_seen_s is None else max(inputs.dt_s,
                                                             inputs.now_s - s.last_seen_s)
        s.last_seen_s, s.last_bearing_rad = inputs.now_s, theta
        s.z_m, s.theta_rad = s.des_z.update(z), s.des_theta.update(theta)
        s.gain_k_per_s = self.tuning.step(s.gain_k_per_s,
                                          s.des_z.forecast(self.p.forecast_steps), te_s)
        s.u_mps, s.r_radps = follower_law(s.z_m, s.theta_rad, s.z0_m, s.theta0_rad,
                                          s.gain_k_per_s, self.p.camera_offset_l_m,
                                          self.limits, self.p.exact_linearising)
        s.pan_rad = self.tracker.track(s.pan_rad, self.camera.offset_rad(blob.x))

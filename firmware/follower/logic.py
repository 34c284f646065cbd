"""The follower's control step, pure: camera blocks in, wheel speeds, pan and state out.

Per tick with a new frame: the largest blob of the leader's signature -> range z and bearing
theta (pinhole model and pan angle) -> pan servo steps towards it -> DES on z and theta
(eqs. 11-16) -> gain K by eq. (19) on the m-step forecast (15) -> eq. (17) (or its
exact-linearising variant), saturated. Without a new frame (camera busy) the last command
holds. With no blob for ``target_lost_s``, or theta beyond the pan limits, the target is
lost: the robot stops, the pan sweeps, and the DES restarts on reacquisition.

Beyond the paper (``docs/control.md``; each a ``[follower]`` option, off by default): the
leader's velocity fed forward into (17) (``feed_forward``: estimated from the marker's track
in the odometry frame, or the leader's broadcast with the estimate as fallback), each
measurement re-registered to now with odometry (``reregister``), and K bounded by the loop
delay (``gain_law = "delay_limited"``). With any of them on, the law runs every tick on the
latest odometry, not only on a new frame.

Where to look: at boot the camera points where the leader is when the follower is in its
slot (pan = theta0), and a sweep starts towards theta0's side; after a loss it starts
towards the side where the leader was last seen (it left the field of view there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from agc.firmware.control.des import DoubleExponentialSmoother
from agc.firmware.control.laws import GainTuning, Limits, follower_law
from agc.firmware.control.slot import (
    LeaderFrameSlot,
    LeaderMotion,
    UnicycleTrack,
    blend,
    leader_frame_law,
    slot_in_leader_frame,
)
from agc.firmware.control.tracking import (
    MarkerTrack,
    Pose,
    RadioVelocity,
    marker_from_odometry,
    marker_in_odometry,
    to_robot_frame,
)
from agc.firmware.control.vision import CameraModel, PanTracker
from agc.firmware.drivers.pixy2_codec import Block
from agc.firmware.params import FollowerSection
from agc.link.messages import FormationCommand, LeaderVelocity, RobotState, StopCommand

MIN_MARKER_SEPARATION_M = 0.05
"""heading_marker_signature: two markers closer than this give no heading (a blob mistaken)."""
EDGE_MARGIN_PX = 1.0
ROUND_TOLERANCE_PX = 2
"""heading_marker_signature: the second marker's blob is used only clear of the image's left
and right edges by this much and as wide as high within this (a ball's, whole: one cut by
the top or bottom edge is less high than wide)."""
ESTIMATE_MIN_SPEED_MPS = 0.1
"""slot_frame leader: below this estimated leader speed, beta is held (no broadcast)."""


@dataclass
class FollowerState:
    des_z: DoubleExponentialSmoother
    des_theta: DoubleExponentialSmoother
    gain_k_per_s: float
    z0_m: float
    theta0_rad: float
    track: MarkerTrack
    """The marker in the odometry frame (feed-forward and re-registration)."""
    radio: RadioVelocity
    """The leader's freshest broadcast and its weight in the feed-forward."""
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
    target_velocity_mps: tuple[float, float] = (0.0, 0.0)
    """The leader's velocity fed forward, in the follower's frame (TV_X, TV_Y)."""
    slot: LeaderFrameSlot = field(default_factory=LeaderFrameSlot)
    """Beyond the paper (``slot_frame = "leader"``): the slot's course in the leader's frame."""
    course: UnicycleTrack | None = None
    """Beyond the paper (``slot_frame = "leader"``): the leader's motion from its track."""
    pan_ready_s: float | None = None
    """Beyond the paper: frames before this time were taken while the pan servo was still
    moving to its command (the bearing is not pan + offset) and are not used. None: not
    booted (the servo is centred)."""


@dataclass(frozen=True)
class FollowerInputs:
    now_s: float
    dt_s: float
    blocks: tuple[Block, ...] | None
    """None: no new frame this tick (camera busy or not answering)."""
    formation: tuple[FormationCommand, ...] = ()
    stops: tuple[StopCommand, ...] = ()
    pose: Pose | None = None
    """The follower's odometry pose this tick (None: no odometry; the options beyond the
    paper then act as off)."""
    leader_velocity: tuple[LeaderVelocity, ...] = ()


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
        self.every_tick = p.reregister or p.feed_forward != "none" or \
            p.gain_law != "paper"
        """Beyond the paper: the law runs every tick, on the latest odometry."""

    def new_state(self) -> FollowerState:
        p = self.p
        k0 = p.gain_k_initial_per_s
        if p.gain_law == "delay_limited":
            k0 = p.delay_limit_k_per_s if p.feed_forward != "none" else \
                min(k0, p.delay_limit_k_per_s)
        return FollowerState(DoubleExponentialSmoother(p.des_gamma_z, p.des_lambda_z),
                             DoubleExponentialSmoother(p.des_gamma_theta, p.des_lambda_theta),
                             k0, p.z0_m, p.theta0_rad,
                             MarkerTrack(p.track_gamma, p.track_lambda),
                             RadioVelocity(p.leader_velocity_timeout_s, p.feed_forward_blend_s,
                                           p.heading_offset_s),
                             pan_rad=self.tracker.clamp(p.theta0_rad),
                             sweep_direction=-1 if p.theta0_rad < 0 else 1,
                             course=UnicycleTrack(p.leader_track_accel_mps2,
                                                  p.leader_track_curvature_walk,
                                                  p.leader_track_noise_m)
                             if p.slot_frame == "leader" else None)

    def step(self, s: FollowerState, inputs: FollowerInputs) -> tuple[float, float]:
        for cmd in inputs.formation:
            if cmd.robot_id == self.robot_id:
                s.z0_m, s.theta0_rad = cmd.z0_m, cmd.theta0_rad
                s.formation_updates += 1
        for stop in inputs.stops:
            s.emergency_stopped = bool(stop.engaged)
        if s.pan_ready_s is None and self.every_tick:
            # boot: the servo is centred and turns to theta0 now. (The paper's pipeline takes
            # those first frames as if it looked at theta0 already; its DES smooths the error.)
            s.pan_ready_s = inputs.now_s + abs(s.pan_rad) / self.p.pan_servo_rate_radps
        for v in inputs.leader_velocity:
            s.radio.receive(inputs.now_s, v.u_mps, v.r_radps, v.heading_rad)
        s.radio.step(inputs.now_s, inputs.dt_s)
        if inputs.blocks is not None:
            self._measure(s, inputs)
        lost = s.last_seen_s is None or inputs.now_s - s.last_seen_s > self.p.target_lost_s
        if not lost and self.every_tick:
            self._law(s, inputs)
        if lost:
            if s.state != RobotState.TARGET_LOST and s.last_bearing_rad is not None:
                # just lost: it left the view on the side it was last seen on
                s.sweep_direction = 1 if s.last_bearing_rad >= s.pan_rad else -1
            s.lost_samples += 1
            s.des_z.reset()
            s.des_theta.reset()
            s.track.reset()
            s.u_mps = s.r_radps = 0.0
            pan, s.sweep_direction = self.tracker.sweep(s.pan_rad, s.sweep_direction,
                                                        inputs.dt_s)
            self._turn_pan(s, inputs.now_s, pan)
            s.state = RobotState.TARGET_LOST
        else:
            s.state = RobotState.MOVING if (s.u_mps or s.r_radps) else RobotState.NONE
        if s.emergency_stopped:  # the camera keeps tracking; the wheels stay still
            s.u_mps = s.r_radps = 0.0
            s.state = RobotState.EMERGENCY_STOP
        return s.u_mps, s.r_radps

    def _measure(self, s: FollowerState, inputs: FollowerInputs) -> None:
        ours = [b for b in inputs.blocks or () if b.signature == self.p.marker_signature]
        if not ours or s.pan_ready_s is not None and inputs.now_s < s.pan_ready_s:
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
        if inputs.pose is not None and self.every_tick:
            seen = marker_in_odometry(inputs.pose, self.p.camera_offset_l_m, z, theta)
            s.track.update(inputs.now_s, *seen)
            if s.course is not None:
                s.course.update(inputs.now_s, *seen)
                self._heading_from_markers(s, inputs, seen)
        s.gain_k_per_s = self._gain(s.gain_k_per_s, s.des_z.forecast(self.p.forecast_steps),
                                    te_s)
        if not self.every_tick:
            s.u_mps, s.r_radps = follower_law(s.z_m, s.theta_rad, s.z0_m, s.theta0_rad,
                                              s.gain_k_per_s, self.p.camera_offset_l_m,
                                              self.limits, self.p.exact_linearising)
        self._turn_pan(s, inputs.now_s, self.tracker.track(s.pan_rad,
                                                           self.camera.offset_rad(blob.x)))

    def _heading_from_markers(self, s: FollowerState, inputs: FollowerInputs,
                              main: tuple[float, float]) -> None:
        """Beyond the paper (``heading_marker_signature``): the line from the leader's main
        marker (``main``, odometry frame) to its second one, ahead of it, is the leader's
        heading; fused into its track's filter. Only with the second's blob whole and
        ``MIN_MARKER_SEPARATION_M`` or more from the main one."""
        p = self.p
        if not p.heading_marker_signature or s.course is None or inputs.pose is None:
            return
        front = [b for b in inputs.blocks or () if b.signature == p.heading_marker_signature]
        if not front:
            return
        blob = max(front, key=lambda b: b.width * b.height)
        if not self._whole(blob):
            return
        z, theta = self.camera.range_bearing(blob.x, blob.width, s.pan_rad)
        fx, fy = marker_in_odometry(inputs.pose, p.camera_offset_l_m, z, theta)
        dx, dy = fx - main[0], fy - main[1]
        if math.hypot(dx, dy) < MIN_MARKER_SEPARATION_M:
            return
        s.course.update_heading(inputs.now_s, math.atan2(dy, dx), p.heading_marker_noise_rad)

    def _whole(self, blob: Block) -> bool:
        """A ball's blob, not cut by the image's edges: its range and centre are then true
        (one cut by a side touches it, or is narrower than high; by the top or bottom, it is
        less high than wide)."""
        left, right = blob.x - blob.width / 2, blob.x + blob.width / 2
        return (left > EDGE_MARGIN_PX and right < self.camera.width_px - EDGE_MARGIN_PX
                and abs(blob.width - blob.height) <= ROUND_TOLERANCE_PX)

    def _turn_pan(self, s: FollowerState, now_s: float, pan_rad: float) -> None:
        """Command the pan; beyond the paper, frames until the servo can be there are not used
        (a re-registered bearing must be where the camera looked)."""
        if self.every_tick:
            ready_s = now_s + abs(pan_rad - s.pan_rad) / self.p.pan_servo_rate_radps
            s.pan_ready_s = max(s.pan_ready_s or 0.0, ready_s)
        s.pan_rad = pan_rad

    def _gain(self, gain_k_per_s: float, forecast_z_m: float, te_s: float) -> float:
        """Eq. (19); ``delay_limited``: at most ``delay_limit_k_per_s``, and held there when
        the leader's velocity is fed forward (the bound of (10) that (19) shrinks is gone)."""
        p = self.p
        if p.gain_law == "delay_limited" and p.feed_forward != "none":
            return p.delay_limit_k_per_s
        k = self.tuning.step(gain_k_per_s, forecast_z_m, te_s)
        return min(k, p.delay_limit_k_per_s) if p.gain_law == "delay_limited" else k

    def _law(self, s: FollowerState, inputs: FollowerInputs) -> None:
        """Eq. (17) (or its exact form) with the options beyond the paper, every tick."""
        p = self.p
        z, theta = s.des_z.smoothed, s.des_theta.smoothed
        if z is None or theta is None:
            return
        if p.reregister and inputs.pose is not None and s.track.samples:
            z, theta = marker_from_odometry(inputs.pose, p.camera_offset_l_m,
                                            *s.track.position_at(inputs.now_s))
        s.z_m, s.theta_rad = z, theta
        if p.slot_frame == "leader":
            self._leader_frame_law(s, inputs)
            return
        s.target_velocity_mps = self._target_velocity(s, inputs)
        s.u_mps, s.r_radps = follower_law(z, theta, s.z0_m, s.theta0_rad, s.gain_k_per_s,
                                          p.camera_offset_l_m, self.limits,
                                          p.exact_linearising, s.target_velocity_mps)

    def _leader_frame_law(self, s: FollowerState, inputs: FollowerInputs) -> None:
        """``slot_frame = "leader"`` (``agc.firmware.control.slot``): the slot in the leader's
        frame, its heading and velocity from the broadcast blended into the track's."""
        p = self.p
        if inputs.pose is None or s.track.samples < 2 or s.course is None:
            return
        motion = s.course.motion(inputs.now_s)
        velocity = s.course.velocity_mps()
        w = 0.0
        if p.feed_forward == "radio":
            s.radio.learn_offset(inputs.now_s, velocity, inputs.dt_s)
            w = s.radio.weight
            if w > 0.0:
                r = s.radio
                motion = blend(motion, LeaderMotion(r.u_mps, r.r_radps,
                                                    r.heading_at(inputs.now_s)), w)
                bx, by = r.velocity_mps(inputs.now_s)
                velocity = (velocity[0] + w * (bx - velocity[0]),
                            velocity[1] + w * (by - velocity[1]))
        slot_m = slot_in_leader_frame(s.z0_m, s.theta0_rad, p.camera_offset_l_m)
        # the estimate's (u, r) are noisy where the leader is slow: its curvature, which sets
        # beta, only above ESTIMATE_MIN_SPEED_MPS (the broadcast's is the command, exact)
        s.slot.min_speed_mps = LeaderFrameSlot.min_speed_mps + (1.0 - w) * (
            ESTIMATE_MIN_SPEED_MPS - LeaderFrameSlot.min_speed_mps)
        s.slot.update(inputs.now_s, slot_m, motion)
        error, target = s.slot.error_and_velocity(inputs.pose, p.camera_offset_l_m,
                                                  s.track.position_at(inputs.now_s), slot_m,
                                                  motion, velocity)
        s.target_velocity_mps = target
        s.u_mps, s.r_radps = self.limits.clip(*leader_frame_law(error, target, s.gain_k_per_s,
                                                                p.camera_offset_l_m))

    def _target_velocity(self, s: FollowerState, inputs: FollowerInputs) -> tuple[float, float]:
        """(TV_X, TV_Y): the track's trend (``estimate``), or the broadcast blended into it
        by its weight (``radio``); in the follower's frame."""
        if self.p.feed_forward == "none" or inputs.pose is None or s.track.samples < 2:
            return 0.0, 0.0
        vx, vy = s.track.velocity_mps()
        if self.p.feed_forward == "radio":
            s.radio.learn_offset(inputs.now_s, (vx, vy), inputs.dt_s)
            w = s.radio.weight
            if w > 0.0:
                bx, by = s.radio.velocity_mps(inputs.now_s)
                vx, vy = w * bx + (1.0 - w) * vx, w * by + (1.0 - w) * vy
        return to_robot_frame(inputs.pose[2], vx, vy)

"""Beyond the paper: the follower's slot held in the leader's frame (``[follower] slot_frame =
"leader"``, ``docs/control.md`` section 5). Pure; no clock (times are arguments).

The paper's slot (eq. 2) is a fixed point in the follower's own frame: the follower holds the
leader at (z0, theta0) whatever the leader's heading. For robots under one rigid load that is
wrong in a turn: the load needs each carrying point at a fixed place in the *load's* frame,
and in a turn every robot must head across its radius from the turn's centre, so the robots'
headings differ and a slot fixed in each one's own frame is a different place for each.

Here the slot is the follower's axle at ``slot_m`` = s in the leader's frame (its axle from the
leader's axle): A* = M + R(h_L) s, M the leader's marker (the track, odometry frame). A
reference robot at A* moves with V_A* = u_L (cos h_L, sin h_L) + r_L J R(h_L) s (J: a quarter
turn left), so it heads psi* = h_L + beta with beta the direction of (u_L - r_L s_y, r_L s_x):
the follower's camera is to be L ahead of A* along psi*,
    P* = A* + L (cos psi*, sin psi*),   V_P* = V_A* + L (r_L + beta') J (cos psi*, sin psi*),
and eq. (6) for the camera point P, P' = R(h)(u, L r), solved exactly:
    (u, L r) = R(-h) (V_P* + K (P* - P))                                         (17 leader)
With the follower's heading at psi*, P* - P is exactly the axle's error A* - A.

The leader's (u_L, r_L, h_L): its broadcast (``RadioVelocity``) or, without the radio, a
Kalman filter on a unicycle fed with the marker's positions (``UnicycleTrack``). beta is
held while the leader stands (it has no direction then); the leader's arcs (``[leader]
arc_curvature_max_per_m``) keep it defined while the leader moves (a turn on the spot would
ask the followers to move sideways).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from agc.firmware.control.odometry import wrap_angle
from agc.firmware.control.tracking import Pose, camera_point, to_robot_frame


def slot_in_leader_frame(z0_m: float, theta0_rad: float,
                         offset_l_m: float) -> tuple[float, float]:
    """s, the follower's axle from the leader's axle in the leader's frame, for the slot
    (z0, theta0) with both robots heading the same way: -(q0 + (L, 0))."""
    return -(z0_m * math.cos(theta0_rad) + offset_l_m), -z0_m * math.sin(theta0_rad)


@dataclass(frozen=True)
class LeaderMotion:
    """The leader's forward speed, yaw rate and heading (the follower's odometry frame)."""

    u_mps: float
    r_radps: float
    heading_rad: float


def blend(a: LeaderMotion, b: LeaderMotion, weight: float) -> LeaderMotion:
    """(1 - w) a + w b, the heading along the shorter way."""
    return LeaderMotion(a.u_mps + weight * (b.u_mps - a.u_mps),
                        a.r_radps + weight * (b.r_radps - a.r_radps),
                        a.heading_rad + weight * wrap_angle(b.heading_rad - a.heading_rad))


@dataclass
class LeaderFrameSlot:
    """beta, the slot's course minus the leader's heading, and its rate; and the law."""

    min_speed_mps: float = 0.02
    beta_rad: float = 0.0
    beta_rate_radps: float = 0.0
    t_s: float | None = None

    def update(self, t_s: float, slot_m: tuple[float, float], leader: LeaderMotion) -> None:
        """beta from the leader's (u, r); held (rate 0) while the leader is too slow."""
        if leader.u_mps < self.min_speed_mps:
            self.beta_rate_radps, self.t_s = 0.0, t_s
            return
        sx, sy = slot_m
        beta = math.atan2(leader.r_radps * sx, leader.u_mps - leader.r_radps * sy)
        if self.t_s is not None and t_s > self.t_s:
            self.beta_rate_radps = wrap_angle(beta - self.beta_rad) / (t_s - self.t_s)
        self.beta_rad, self.t_s = beta, t_s

    def error_and_velocity(self, pose: Pose, offset_l_m: float, marker_m: tuple[float, float],
                           slot_m: tuple[float, float], leader: LeaderMotion,
                           marker_velocity_mps: tuple[float, float]
                           ) -> tuple[tuple[float, float], tuple[float, float]]:
        """(P* - P, V_P*), both in the follower's frame (module docstring)."""
        c, s = math.cos(leader.heading_rad), math.sin(leader.heading_rad)
        ax, ay = c * slot_m[0] - s * slot_m[1], s * slot_m[0] + c * slot_m[1]  # R(h_L) s
        psi = leader.heading_rad + self.beta_rad
        cp, sp = math.cos(psi), math.sin(psi)
        px, py = camera_point(pose, offset_l_m)
        ex = marker_m[0] + ax + offset_l_m * cp - px
        ey = marker_m[1] + ay + offset_l_m * sp - py
        turn = offset_l_m * (leader.r_radps + self.beta_rate_radps)
        vx = marker_velocity_mps[0] - leader.r_radps * ay - turn * sp
        vy = marker_velocity_mps[1] + leader.r_radps * ax + turn * cp
        return to_robot_frame(pose[2], ex, ey), to_robot_frame(pose[2], vx, vy)


def leader_frame_law(error_m: tuple[float, float], velocity_mps: tuple[float, float],
                     gain_k_per_s: float, offset_l_m: float) -> tuple[float, float]:
    """(u, r) = (W_X, W_Y / L), W = V_P* + K (P* - P) in the follower's frame (unsaturated)."""
    wx = velocity_mps[0] + gain_k_per_s * error_m[0]
    wy = velocity_mps[1] + gain_k_per_s * error_m[1]
    return wx, wy / offset_l_m


HEADING_GATE_SIGMAS = 3.0
HEADING_REFUSALS = 30
"""UnicycleTrack.update_heading: a heading this many sigmas off the filter's is refused, but
for the HEADING_REFUSALS-th in a row (half a second of frames at 60 a second)."""


@dataclass
class UnicycleTrack:
    """The leader's pose, speed and curvature from the marker's positions alone, without
    communication: an extended Kalman filter on a unicycle (x, y, h, u, c; h' = c u), measured
    in x and y with ``noise_m``. u is a random walk of ``accel_mps2`` per root second, the
    curvature c one of ``curvature_walk`` (1/m) per root metre *driven*: a Pioneer's axle moves
    along its heading, so the track's bends give its heading, and a still leader keeps it (a
    yaw-rate random walk in time lets the heading wander while the leader stands). A
    velocity's direction (the DES trend's) gives the heading only with the noise of a
    derivative. Starts at rest heading ``heading_rad`` (the team boots aligned). Odometry
    frame; times are arguments; raises nothing."""

    accel_mps2: float = 0.3
    curvature_walk: float = 1.0
    noise_m: float = 0.01
    heading_rad: float = 0.0
    state: list[float] | None = None
    cov: list[list[float]] = field(default_factory=list)
    t_s: float = 0.0
    refused_headings: int = 0
    """Heading measurements refused in a row (``update_heading``)."""

    def update(self, t_s: float, x_m: float, y_m: float) -> None:
        if self.state is None:
            self.state = [x_m, y_m, self.heading_rad, 0.0, 0.0]
            n2 = self.noise_m ** 2
            self.cov = [[n2 if i == j and i < 2 else 0.0 for j in range(5)] for i in range(5)]
            self.cov[2][2], self.cov[3][3], self.cov[4][4] = 1e-4, 1e-4, 1e-2
            self.t_s = t_s
            return
        self._predict(t_s - self.t_s)
        self.t_s = t_s
        x, p = self.state, self.cov
        r2 = self.noise_m ** 2
        s00, s01, s11 = p[0][0] + r2, p[0][1], p[1][1] + r2
        det = s00 * s11 - s01 * s01
        i00, i01, i11 = s11 / det, -s01 / det, s00 / det
        gain = [(p[i][0] * i00 + p[i][1] * i01, p[i][0] * i01 + p[i][1] * i11)
                for i in range(5)]
        dx, dy = x_m - x[0], y_m - x[1]
        self.state = [x[i] + gain[i][0] * dx + gain[i][1] * dy for i in range(5)]
        self.state[2] = wrap_angle(self.state[2])
        self.cov = [[p[i][j] - gain[i][0] * p[0][j] - gain[i][1] * p[1][j] for j in range(5)]
                    for i in range(5)]

    def update_heading(self, t_s: float, heading_rad: float, noise_rad: float) -> None:
        """A measurement of the leader's heading itself (its two markers' line), with
        ``noise_rad``; none before the first position. One beyond ``HEADING_GATE_SIGMAS`` of
        what the filter expects is refused (a blob mistaken), unless ``HEADING_REFUSALS``
        came in a row: then the filter, confident and wrong (booted misaligned, a still
        leader that turned), takes the heading as measured."""
        if self.state is None:
            return
        self._predict(t_s - self.t_s)
        self.t_s = max(self.t_s, t_s)
        x, p = self.state, self.cov
        s = p[2][2] + noise_rad ** 2
        innovation = wrap_angle(heading_rad - x[2])
        if innovation ** 2 > HEADING_GATE_SIGMAS ** 2 * s:
            self.refused_headings += 1
            if self.refused_headings < HEADING_REFUSALS:
                return
            for i in range(5):  # forget what the filter believed of the heading
                p[i][2] = p[2][i] = 0.0
            p[2][2] = 1.0  # rad^2: anything
            s = p[2][2] + noise_rad ** 2
        self.refused_headings = 0
        gain = [p[i][2] / s for i in range(5)]
        self.state = [x[i] + gain[i] * innovation for i in range(5)]
        self.state[2] = wrap_angle(self.state[2])
        self.cov = [[p[i][j] - gain[i] * p[2][j] for j in range(5)] for i in range(5)]

    def _predict(self, dt_s: float) -> None:
        if dt_s <= 0 or self.state is None:
            return
        x, y, h, u, c = self.state
        ch, sh = math.cos(h), math.sin(h)
        self.state = [x + u * ch * dt_s, y + u * sh * dt_s, wrap_angle(h + c * u * dt_s), u, c]
        f = [[1.0, 0.0, -u * sh * dt_s, ch * dt_s, 0.0],
             [0.0, 1.0, u * ch * dt_s, sh * dt_s, 0.0],
             [0.0, 0.0, 1.0, c * dt_s, u * dt_s],
             [0.0, 0.0, 0.0, 1.0, 0.0],
             [0.0, 0.0, 0.0, 0.0, 1.0]]
        p = self.cov
        fp = [[sum(f[i][k] * p[k][j] for k in range(5)) for j in range(5)] for i in range(5)]
        self.cov = [[sum(fp[i][k] * f[j][k] for k in range(5)) for j in range(5)]
                    for i in range(5)]
        self.cov[3][3] += self.accel_mps2 ** 2 * dt_s
        self.cov[4][4] += self.curvature_walk ** 2 * abs(u) * dt_s

    def motion(self, t_s: float) -> LeaderMotion:
        """The leader's motion predicted to ``t_s`` (at rest before the first sample)."""
        if self.state is None:
            return LeaderMotion(0.0, 0.0, self.heading_rad)
        _, _, h, u, c = self.state
        return LeaderMotion(u, c * u, wrap_angle(h + c * u * max(0.0, t_s - self.t_s)))

    def velocity_mps(self) -> tuple[float, float]:
        if self.state is None:
            return 0.0, 0.0
        h, u = self.state[2], self.state[3]
        return u * math.cos(h), u * math.sin(h)

"""The recorder: every body's true pose at a fixed rate, the events, and the summary.

Samples at ``RATE_HZ`` on the world clock. Trajectories are written as CSV with ``repr``
floats, so their sha256 is a bit-exact fingerprint of the run.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

from agc.hil.operator import ScriptedOperator
from agc.hil.world import World
from agc.link.messages import RobotState

RATE_HZ = 50.0


def _stats(values: list[float]) -> dict:
    if not values:
        return {"mean": None, "min": None, "max": None, "p95": None}
    s = sorted(values)
    return {"mean": sum(s) / len(s), "min": s[0], "max": s[-1],
            "p95": s[min(len(s) - 1, int(0.95 * len(s)))]}


class Recorder:
    def __init__(self, world: World, operator: ScriptedOperator) -> None:
        self.world, self.operator = world, operator
        self.names = sorted(world.rigs)
        self.rows: list[tuple] = []
        self.events: list[dict] = []
        self._last_state: dict[int, RobotState] = {}
        world.every(1.0 / RATE_HZ, self.sample, reads_bodies=True)

    def sample(self, now_s: float) -> None:
        row = [round(now_s, 6)]
        for name in self.names:
            r = self.world.rigs[name].robot
            row += [r.x_m, r.y_m, r.heading_rad]
        self.rows.append(tuple(row))
        self.world.check_collisions(now_s)
        for robot_id, t in self.operator.telemetry.items():
            prev = self._last_state.get(robot_id, RobotState.NONE)
            for flag, kind in ((RobotState.TARGET_LOST, "target_lost"),
                               (RobotState.WATCHDOG_STOP, "watchdog_stop"),
                               (RobotState.EMERGENCY_STOP, "emergency_stop")):
                if t.state & flag and not prev & flag:
                    self.events.append({"t_s": now_s, "event": kind, "robot_id": robot_id})
            self._last_state[robot_id] = t.state

    def trajectories_csv(self) -> str:
        head = ["t_s"] + [f"{n}_{k}" for n in self.names for k in ("x_m", "y_m", "heading_rad")]
        lines = [",".join(head)] + [",".join(repr(v) for v in row) for row in self.rows]
        return "\n".join(lines) + "\n"

    def all_events(self) -> list[dict]:
        ev = [{"t_s": t, "event": "waypoint_reached", "waypoint": i + 1}
              for i, t in enumerate(self.operator.reached_s)]
        ev += [{"t_s": t, "event": "collision", "a": a, "b": b}
               for t, a, b in self.world.collision_events]
        ev += self.events
        return sorted(ev, key=lambda e: (e["t_s"], e["event"]))

    def distances(self) -> dict[str, list[float]]:
        sc = self.world.scenario
        idx = {n: 1 + 3 * i for i, n in enumerate(self.names)}
        pairs = [(sc.leader.name, f.name, f"leader-{f.name}") for f in sc.followers]
        fs = sc.followers
        pairs += [(a.name, b.name, f"{a.name}-{b.name}")
                  for i, a in enumerate(fs) for b in fs[i + 1:]]
        return {key: [math.hypot(row[idx[a]] - row[idx[b]], row[idx[a] + 1] - row[idx[b] + 1])
                      for row in self.rows] for a, b, key in pairs}

    def follower_summary(self) -> dict:
        out = {}
        for f in self.world.scenario.followers:
            tel = [t for _, t in self.operator.telemetry_log if t.robot_id == f.robot_id]
            seen = [t for t in tel if not t.state & RobotState.TARGET_LOST
                    and math.isfinite(t.z_m)]
            err = [(t.theta_rad - t.theta0_rad) ** 2 for t in seen]
            out[f.name] = {
                "z_mean_m": sum(t.z_m for t in seen) / len(seen) if seen else None,
                "theta_rms_error_rad": math.sqrt(sum(err) / len(err)) if err else None,
                "K_mean": sum(t.gain_k_per_s for t in seen) / len(seen) if seen else None,
                "target_lost_samples": sum(1 for t in tel if t.state & RobotState.TARGET_LOST),
                "telemetry_samples": len(tel)}
        return out

    FAILSAFES = {"watchdog_stop_s": RobotState.WATCHDOG_STOP,
                 "target_lost_s": RobotState.TARGET_LOST,
                 "emergency_stop_s": RobotState.EMERGENCY_STOP}

    def failsafes(self) -> dict:
        """Per robot: how long each failsafe held it stopped, from its telemetry (each sample
        stands for the time until the next one; a process killed and started again reports
        nothing while it is down: that time is in ``restarts``), and the motor board's
        serial timeouts."""
        out = {}
        for spec in self.world.scenario.robots:
            tel = [(t, m) for t, m in self.operator.telemetry_log if m.robot_id == spec.robot_id]
            held = dict.fromkeys(self.FAILSAFES, 0.0)
            for (t0, m), (t1, _) in zip(tel, tel[1:], strict=False):
                for key, flag in self.FAILSAFES.items():
                    if m.state & flag and t1 - t0 < 1.0:  # a gap of a second: it was down
                        held[key] += t1 - t0
            out[spec.name] = {k: round(v, 3) for k, v in held.items()}
            out[spec.name]["motor_timeouts"] = self.world.rigs[spec.name].motors.timeouts
        return out

    def deadlines(self, final: dict[str, dict]) -> dict:
        """Per process: its own final report (ticks, overruns, missed) when it stopped
        cleanly, else its last telemetry's counters (ticks unknown)."""
        out = {}
        for spec in self.world.scenario.robots:
            if spec.name in final:
                out[spec.name] = final[spec.name]
                continue
            last = self.operator.telemetry.get(spec.robot_id)
            out[spec.name] = {"ticks": None, "overruns": last.overruns if last else None,
                              "missed": last.missed_periods if last else None}
        return out

    def telemetry_csv(self) -> str:
        keys = ("robot_id", "state", "waypoint_id", "x_m", "y_m", "heading_rad", "u_mps",
                "r_radps", "z_m", "theta_rad", "gain_k_per_s", "z0_m", "theta0_rad",
                "overruns", "missed_periods", "rejected_bad_tag", "rejected_replay",
                "rejected_unknown_sender", "rejected_malformed")
        lines = [",".join(("t_s",) + keys)]
        for t, msg in self.operator.telemetry_log:
            lines.append(",".join([repr(round(t, 6))] + [repr(int(getattr(msg, k)))
                                  if k == "state" else repr(getattr(msg, k)) for k in keys]))
        return "\n".join(lines) + "\n"

    def write(self, run_dir: Path, extra: dict, final_reports: dict[str, dict]) -> dict:
        csv = self.trajectories_csv()
        (run_dir / "trajectories.csv").write_text(csv)
        (run_dir / "telemetry.csv").write_text(self.telemetry_csv())
        events = self.all_events()
        (run_dir / "events.json").write_text(json.dumps(events, indent=1))
        sc, op = self.world.scenario, self.operator
        radios = [r.radio for r in self.world.rigs.values()] + [op.radio]
        lost = sum(self.world.air.stats.lost.values())
        summary = {
            "scenario": sc.name, "seed": self.world.seed,
            "sim_time_s": self.world.now_s,
            "waypoints": {"total": len(sc.waypoints), "reached": len(op.reached_s),
                          "times_s": op.reached_s},
            "distances_m": {k: _stats(v) for k, v in self.distances().items()},
            "followers": self.follower_summary(),
            "link": {"sent": sum(r.stats.tx_requests for r in radios),
                     "delivered": sum(r.stats.rx_delivered for r in radios),
                     "lost": lost, "retries": sum(r.tx.stats.retries for r in radios),
                     "no_ack": sum(r.tx.stats.no_ack for r in radios)},
            "deadlines": self.deadlines(final_reports),
            "collisions": len(self.world.collision_events),
            "motor_timeouts": {n: r.motors.timeouts for n, r in self.world.rigs.items()},
            "failsafes": self.failsafes(),
            "events": len(events),
            "trajectory_sha256": hashlib.sha256(csv.encode()).hexdigest(),
        }
        summary.update(extra)
        (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
        return summary

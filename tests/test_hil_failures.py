"""Failure is never success, and nothing recorded is lost: ``agc-hil run`` as a user runs it,
with processes that crash, signals, SIGKILL of the harness itself, two runs at once."""

import json
import os
import select
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow
WAIT_S = 60.0


class Run:
    """``agc-hil run`` in a session of its own; its stderr (the progress bar) read as it
    comes, so a test can wait for a simulated time to be reached."""

    def __init__(self, tmp_path: Path, *args: str) -> None:
        self.proc = subprocess.Popen([sys.executable, "-m", "agc.hil.cli", "run",
                                      "--no-ground-station", "--no-plots", *args], cwd=tmp_path,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                     text=True, start_new_session=True)
        self.stderr = ""
        self._changed = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        while chunk := self.proc.stderr.read(64):
            with self._changed:
                self.stderr += chunk
                self._changed.notify_all()

    def wait_sim_s(self, n: int, total: int) -> None:
        """Until the progress bar shows ``n`` simulated seconds done."""
        with self._changed:
            if not self._changed.wait_for(lambda: f"| {n}/{total} sim s" in self.stderr,
                                          timeout=WAIT_S):
                raise AssertionError(f"never reached {n} s: {self.stderr[-300:]}")

    def finish(self) -> int:
        self.proc.wait(timeout=WAIT_S)
        self._reader.join(timeout=WAIT_S)
        return self.proc.returncode


def _wait_gone(pid: int) -> None:
    """Until process ``pid`` (not our child) has exited: its pidfd becomes readable."""
    try:
        fd = os.pidfd_open(pid)
    except ProcessLookupError:
        return
    try:
        assert select.select([fd], [], [], WAIT_S)[0], f"process {pid} still there"
    finally:
        os.close(fd)


def _sim_time_s(run_dir: Path) -> float:
    """The last whole trajectory row's time (0 before any)."""
    try:
        lines = (run_dir / "trajectories.csv").read_text().splitlines()
    except OSError:
        return 0.0
    whole = [ln for ln in lines[1:] if ln.count(",") == lines[0].count(",")]
    return float(whole[-1].split(",")[0]) if whole else 0.0


def _pid_of(name: str, run_dir: Path) -> int:
    """The process started for ``name`` in ``run_dir`` (its working directory)."""
    for proc in Path("/proc").iterdir():
        try:
            args = (proc / "cmdline").read_bytes().split(b"\0")
            cwd = (proc / "cwd").resolve()
        except OSError:
            continue
        if f"{name}.toml".encode() in args and cwd == run_dir:
            return int(proc.name)
    raise AssertionError(f"no process for {name} in {run_dir}")


def test_a_follower_that_crashes_makes_the_run_fail_and_is_named(tmp_path):
    out = tmp_path / "run"
    run = Run(tmp_path, "--duration", "30", "--out", str(out))
    run.wait_sim_s(2, 30)
    os.kill(_pid_of("follower1", out.resolve()), signal.SIGKILL)
    assert run.finish() == 1, run.stderr
    s = json.loads((out / "summary.json").read_text())
    assert "follower1" in s["stop_reason"] and s["died"]["follower1"]["exit_status"] == -9
    assert "follower1 exited with status -9" in run.stderr


def test_sigterm_and_a_terminal_ctrl_c_are_interrupted_with_records(tmp_path):
    for sig, code in ((signal.SIGTERM, 143), (signal.SIGINT, 130)):
        out = tmp_path / sig.name
        run = Run(tmp_path, "--duration", "60", "--out", str(out))
        run.wait_sim_s(2, 60)
        if sig == signal.SIGINT:
            os.killpg(run.proc.pid, sig)  # a terminal's Ctrl-C: the whole foreground group
        else:
            run.proc.send_signal(sig)
        assert run.finish() == code, run.stderr
        s = json.loads((out / "summary.json").read_text())
        assert s["stop_reason"] == "interrupted" and s["signal"] == sig.name
        assert s["died"] == {} and s["sim_time_s"] >= 2.0
        assert all(status == 0 for status in s["exit_status"].values())


def test_sigkill_of_the_harness_leaves_the_records_and_summarize_rebuilds(tmp_path):
    out = tmp_path / "run"
    run = Run(tmp_path, "--duration", "60", "--out", str(out))
    run.wait_sim_s(4, 60)
    pids = [_pid_of(n, out.resolve()) for n in ("leader", "follower1", "follower2")]
    run.proc.kill()
    run.finish()
    for pid in pids:
        _wait_gone(pid)
    logs = [out / f"{n}.log" for n in ("leader", "follower1", "follower2")]
    for log in logs:  # one line for the lost world, the motors stopped, no traceback
        text = log.read_text()
        assert "Traceback" not in text and "motors commanded to zero" in text, text
    last_tick_s = max(float(p.read_text().rsplit("[", 1)[1].split("]")[0]) for p in logs)
    assert _sim_time_s(out) >= last_tick_s - 1.0
    telemetry = (out / "telemetry.csv").read_text().splitlines()
    assert float(telemetry[-1].split(",")[0]) >= last_tick_s - 1.2
    json.loads((out / "events.json").read_text())
    rebuilt = subprocess.run([sys.executable, "-m", "agc.hil.cli", "summarize", str(out)],
                             capture_output=True, text=True, timeout=WAIT_S)
    assert rebuilt.returncode == 0, rebuilt.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["incomplete"] is True and s["sim_time_s"] >= last_tick_s - 1.0
    assert s["distances_m"]["leader-follower1"]["mean"] is not None


def test_two_runs_started_together_get_two_directories(tmp_path):
    runs = [Run(tmp_path, "--duration", "3") for _ in range(2)]
    for run in runs:
        assert run.finish() == 0, run.stderr
    dirs = sorted((tmp_path / "runs").iterdir())
    assert len(dirs) == 2
    for d in dirs:
        s = json.loads((d / "summary.json").read_text())
        assert s["stop_reason"] == "duration reached" and s["sim_time_s"] >= 3.0

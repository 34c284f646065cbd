"""Benchmark of the radio link: codec cost per frame, and the emulator's added latency.

    python bench/bench_link.py [--packets 250]

1. Codec cost: microseconds per operation for the XBee API frame (AP=2), the 802.15.4 MAC frame
   and the application message, each encoded and decoded, on a 50 Hz waypoint command.
2. Emulator latency: ``agc-air`` runs as its own process with two radios; a host sends waypoint
   commands at 50 Hz on one pty and the other host times each RX frame's arrival. The physical
   floor is what a real pair of modules needs at the same settings: UART time of the TX request
   at the baud rate, CCA + turnaround, airtime at 250 kb/s, UART time of the RX frame. Reported
   as the median and 95th percentile, and their ratio to the floor.

Wall-clock numbers: they vary with the machine's load, which is why they live here and not in
the tests.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
import timeit

import serial

from agc.hil.radio import air as phy
from agc.link import mac, messages, xbee

WAYPOINT = messages.WaypointCommand(1, 0, 1, messages.WaypointFlags.NONE, 2.0, 0.5)
BAUD = 115200


def codec_costs(number: int = 20000) -> dict[str, float]:
    payload = messages.encode(WAYPOINT)
    tx = xbee.TxRequest16(1, 0x0010, 0, payload)
    tx_bytes = xbee.encode(tx)
    frame = mac.data_frame(1, 0x3332, 0x10, mac.AddrMode.SHORT, 1, mac.AddrMode.SHORT, payload,
                           True)
    psdu = mac.encode(frame)
    decoder = xbee.XBeeDecoder(2)
    cases = {
        "message_encode": lambda: messages.encode(WAYPOINT),
        "message_decode": lambda: messages.decode(payload),
        "xbee_encode": lambda: xbee.encode(tx),
        "xbee_decode": lambda: decoder.feed(tx_bytes),
        "mac_encode_with_fcs": lambda: mac.encode(frame),
        "mac_decode_with_fcs": lambda: mac.decode(psdu),
    }
    return {name: min(timeit.repeat(fn, number=number, repeat=3)) / number * 1e6
            for name, fn in cases.items()}


def physical_floor_s() -> float:
    payload = messages.encode(WAYPOINT)
    request = xbee.encode(xbee.TxRequest16(0, 0x0010, 0, payload))
    rx = xbee.encode(xbee.Rx16(0x0001, 40, 0, payload))
    psdu_len = len(mac.encode(mac.data_frame(0, 0x3332, 0x10, mac.AddrMode.SHORT, 1,
                                             mac.AddrMode.SHORT, payload, True)))
    byte_s = 10 / BAUD
    return (len(request) * byte_s + phy.CCA_S + phy.TURNAROUND_S + phy.airtime_s(psdu_len)
            + len(rx) * byte_s)


def emulator_latency(packets: int, rate_hz: float = 50.0) -> list[float]:
    proc = subprocess.Popen([sys.executable, "-m", "agc.hil.radio.cli", "--radio", "gs=0x0001",
                             "--radio", "leader=0x0010", "--baud", str(BAUD)],
                            stdout=subprocess.PIPE, text=True)
    try:
        ports = {info["name"]: info["port"] for info in
                 (json.loads(proc.stdout.readline()) for _ in range(2))}
        gs = serial.serial_for_url(ports["gs"], baudrate=BAUD, timeout=1)
        leader = serial.serial_for_url(ports["leader"], baudrate=BAUD, timeout=1)
        request = xbee.encode(xbee.TxRequest16(0, 0x0010, 0, messages.encode(WAYPOINT)))
        decoder = xbee.XBeeDecoder(2)
        latencies = []
        period_s = 1.0 / rate_hz
        next_s = time.perf_counter()
        for _ in range(packets):
            time.sleep(max(0.0, next_s - time.perf_counter()))
            sent_s = time.perf_counter()
            gs.write(request)
            frames: list = []
            while not frames:
                chunk = leader.read(1)
                if not chunk:
                    raise TimeoutError("no RX frame within 1 s")
                frames = decoder.feed(chunk + leader.read(leader.in_waiting))
            latencies.append(time.perf_counter() - sent_s)
            next_s += period_s
        gs.close()
        leader.close()
        return latencies
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--packets", type=int, default=250, help="waypoint packets at 50 Hz")
    args = parser.parse_args()
    costs = codec_costs()
    print("codec cost per operation (waypoint command, best of 3):")
    for name, us in costs.items():
        print(f"  {name:24s} {us:8.2f} us")
    per_frame_us = sum(costs.values())
    print(f"  {'all six, one frame':24s} {per_frame_us:8.2f} us "
          f"= {per_frame_us / 20000:.2%} of a 20 ms waypoint period")
    floor_s = physical_floor_s()
    lat = sorted(emulator_latency(args.packets))
    median, p95 = statistics.median(lat), lat[int(0.95 * (len(lat) - 1))]
    print(f"\nemulator latency host -> host, {len(lat)} waypoints at 50 Hz, {BAUD} baud:")
    print(f"  physical floor  {floor_s * 1e3:7.3f} ms (UART in + CCA + turnaround + airtime "
          f"+ UART out)")
    print(f"  median          {median * 1e3:7.3f} ms  = {median / floor_s:5.2f} x floor "
          f"(+{(median - floor_s) * 1e3:.3f} ms)")
    print(f"  p95             {p95 * 1e3:7.3f} ms  = {p95 / floor_s:5.2f} x floor")
    print(f"  max             {lat[-1] * 1e3:7.3f} ms")
    print(json.dumps({"codec_us": costs, "floor_ms": floor_s * 1e3, "median_ms": median * 1e3,
                      "p95_ms": p95 * 1e3, "median_over_floor": median / floor_s}))


if __name__ == "__main__":
    main()

"""Resident memory of gyrocompass_node over a long real-time run (issue 11): rate_hz 100, fed at 10 Hz by
ship_motion_node (circulation), RSS read from /proc every 10 s. Prints the RSS after the input history has
filled (310 s) and at the end, and the growth in between; writes bench/results_rss.json.

    .venv/bin/python bench/bench_rss.py [--seconds 1800]
"""

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ENV = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": "90"}
BIN = Path(sys.executable).parent


def rss_kib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise RuntimeError("no VmRSS")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=1800.0)
    args = parser.parse_args()
    compass = subprocess.Popen(
        [str(BIN / "gyrocompass_node"), "--ros-args", "-p", "rate_hz:=100.0"],
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    ship = subprocess.Popen(
        [str(BIN / "ship_motion_node"), "--ros-args", "-p", "rate_hz:=10.0", "-p", "scenario:=circulation"],
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    samples = []
    start = time.monotonic()
    try:
        while time.monotonic() - start < args.seconds:
            time.sleep(10.0)
            samples.append((round(time.monotonic() - start), rss_kib(compass.pid)))
            if sys.stderr.isatty():
                sys.stderr.write(f"\r{samples[-1][0]} s: {samples[-1][1]} KiB\x1b[K")
    finally:
        for process in (ship, compass):
            process.send_signal(signal.SIGINT)
            process.wait(20)
    filled = next(kib for t, kib in samples if t >= 310)
    result = {
        "seconds": args.seconds,
        "rss_at_310_s_kib": filled,
        "rss_end_kib": samples[-1][1],
        "growth_after_310_s_kib": samples[-1][1] - filled,
        "samples": samples,
    }
    print(
        f"gyrocompass_node RSS at 100 Hz: {filled} KiB at 310 s, {samples[-1][1]} KiB at {samples[-1][0]} s "
        f"(growth {samples[-1][1] - filled:+d} KiB)"
    )
    (Path(__file__).parent / "results_rss.json").write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()

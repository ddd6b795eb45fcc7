"""Replay speed: simulated hours per wall second for a 6-hour recording at 10 Hz (issue 4).

Writes the inputs of a 6 h leg sequence (fix + vel at 10 Hz; zig-zag legs at 15 m/s, 60°) once, then
times ``replay`` through the compass pipeline at the node's default 10 Hz, and, as the baselines
measured in the same run, a pass that only reads and deserialises the same bag with rclpy (the I/O
floor of a message-object pipeline), and one that reads it and decodes the fields the sensor takes
with rosmsg.cdr (the floor of replay's own input path). Wall time (and this process's CPU time: from 100k
inputs the sensor runs in a second process), medians; the replay in one process (``processes=1``) is timed
in the same run.
Prints them and writes bench/results_replay.json.

    .venv/bin/python bench/bench_replay.py [--hours 6] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

from gyrocompass_sim.bag.bagio import deserialize, read_bag
from gyrocompass_sim.bag.generate import write_inputs
from gyrocompass_sim.bag.replay import replay
from gyrocompass_sim.rosmsg import cdr
from gyrocompass_sim.sensor.config import PipelineConfig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--hours", type=float, default=6.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--output", default=str(Path(__file__).with_name("results_replay.json")))
    args = parser.parse_args()
    duration = args.hours * 3600.0
    with tempfile.TemporaryDirectory() as tmp:
        inputs = Path(tmp) / "inputs"
        start = time.perf_counter()
        count = write_inputs(inputs, {"scenario": "course-change", "start_time_s": 600.0}, duration, 10.0)
        write_s = time.perf_counter() - start
        read_times, decode_times, replay_times, replay_cpu, one_times = [], [], [], [], []
        for k in range(args.repeats):
            start = time.perf_counter()
            for message in read_bag(inputs):
                deserialize(message)
            read_times.append(time.perf_counter() - start)
            start = time.perf_counter()
            for message in read_bag(inputs):
                if message.topic == "/fix":
                    cdr.decode_navsatfix(message.data)
                else:
                    cdr.decode_twist_stamped(message.data)
            decode_times.append(time.perf_counter() - start)
            start, cpu = time.perf_counter(), time.process_time()
            stats = replay(inputs, Path(tmp) / f"out{k}", PipelineConfig())  # two processes from 100k inputs
            replay_times.append(time.perf_counter() - start)
            replay_cpu.append(time.process_time() - cpu)
            start = time.perf_counter()
            replay(inputs, Path(tmp) / f"one{k}", PipelineConfig(), processes=1)
            one_times.append(time.perf_counter() - start)
    replay_s, read_s = statistics.median(replay_times), statistics.median(read_times)
    decode_s, cpu_s = statistics.median(decode_times), statistics.median(replay_cpu)
    report = {
        "recording_hours": args.hours,
        "input_messages": 2 * count,
        "output_messages": stats.outputs,
        "write_inputs_s": write_s,
        "replay_wall_s": replay_s,
        "replay_wall_s_runs": replay_times,
        "replay_sim_hours_per_wall_s": args.hours / replay_s,
        "replay_speedup_vs_real_time": duration / replay_s,
        "replay_cpu_s_this_process": cpu_s,
        "replay_one_process_wall_s": statistics.median(one_times),
        "replay_one_process_wall_s_runs": one_times,
        "replay_one_process_speedup_vs_real_time": duration / statistics.median(one_times),
        "replay_us_per_tick": 1e6 * replay_s / stats.ticks,
        "baseline_read_deserialise_wall_s": read_s,
        "replay_over_baseline": replay_s / read_s,
        "baseline_read_cdr_decode_wall_s": decode_s,
        "replay_over_cdr_baseline": replay_s / decode_s,
        "load_average_1min": os.getloadavg()[0],
    }
    print(json.dumps(report, indent=2))
    Path(args.output).write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()

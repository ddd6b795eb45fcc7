"""Whole-process start-up of the command line: medians over repeated runs (issue 10).

Goals: ``gyrocompass-sim theory`` <= 0.3 s and a 24 h circulation ``simulate`` <= 0.5 s, whole
process. Each command runs as ``python -m gyrocompass_sim.cli ...`` with this source tree first on
PYTHONPATH; the bare interpreter and ``import numpy`` are measured in the same run as baselines (the
machine is shared: read the ratios). ``--before DIR`` also times another source tree (for example
``git archive <commit> | tar -x -C DIR``) in the same run. ``simulate`` uses the ahead-of-time
module when it is built (``python -m gyrocompass_sim.core._aot_build``; ``--build`` does it first);
``simulate_24h_circulation_jit`` is the same run with it disabled (``GYROCOMPASS_NO_AOT``: numba JIT
from its cache). Writes bench/results_startup.json.

    .venv/bin/python bench/bench_startup.py [--repeats 7] [--before /tmp/before] [--build]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
COMMANDS = {
    "python_bare": ["-c", "pass"],
    "import_numpy": ["-c", "import numpy"],
    "theory": ["-m", "gyrocompass_sim.cli", "theory", "--latitude-deg", "60"],
    "simulate_24h_circulation": [
        "-m",
        "gyrocompass_sim.cli",
        "simulate",
        "--latitude-deg",
        "60",
        "--scenario",
        "circulation",
        "--duration",
        "86400",
        "--output",
        "{out}",
        "--overwrite",
    ],  # fmt: skip
}


def median_wall(args: list[str], tree: Path, repeats: int, extra_env: dict[str, str] | None = None) -> float:
    env = {**os.environ, "PYTHONPATH": str(tree), **(extra_env or {})}
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        args = [a.replace("{out}", str(Path(tmp) / "out.csv")) for a in args]
        # cwd: not a source tree (python -m puts the working directory first on sys.path)
        subprocess.run([sys.executable, *args], env=env, check=True, capture_output=True, cwd=tmp)  # warm up
        for _ in range(repeats):
            start = time.perf_counter()
            subprocess.run([sys.executable, *args], env=env, check=True, capture_output=True, cwd=tmp)
            times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument(
        "--before", type=Path, default=None, help="another source tree to time in the same run"
    )
    parser.add_argument("--output", default=str(Path(__file__).with_name("results_startup.json")))
    parser.add_argument("--build", action="store_true", help="build the ahead-of-time module first")
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT))
    from gyrocompass_sim.core import _aot_build

    if args.build:
        _aot_build.build()
    trees = {"after": ROOT} | ({"before": args.before} if args.before else {})
    report: dict = {"repeats": args.repeats, "goals_s": {"theory": 0.3, "simulate_24h_circulation": 0.5}}
    for label, tree in trees.items():
        report[label] = {name: median_wall(cmd, tree, args.repeats) for name, cmd in COMMANDS.items()}
    report["after"]["simulate_24h_circulation_jit"] = median_wall(
        COMMANDS["simulate_24h_circulation"], ROOT, args.repeats, {"GYROCOMPASS_NO_AOT": "1"}
    )
    report["aot_module_built"] = _aot_build.load() is not None
    report["load_average"] = os.getloadavg()
    after = report["after"]
    report["net_of_numpy_import_s"] = {
        name: after[name] - after["import_numpy"] for name in ("theory", "simulate_24h_circulation")
    }
    if "before" in report:
        report["speedup_before_over_after"] = {
            name: report["before"][name] / after[name] for name in ("theory", "simulate_24h_circulation")
        }
    print(json.dumps(report, indent=2))
    Path(args.output).write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()

"""The README's live-graph block (ship_motion_node + gyrocompass_node + record, then compare) runs as
written: bash in a temporary folder, with the venv's executables on the PATH and this test's
ROS_DOMAIN_ID in place of the README's 7."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

README = Path(__file__).resolve().parent.parent / "README.md"
DOMAIN_ID = 44


def live_block() -> str:
    text = README.read_text()
    match = re.search(r"<!-- live-graph -->\n```sh\n(.*?)```\n<!-- /live-graph -->", text, re.S)
    assert match, "README has no live-graph block"
    return match.group(1)


def test_readme_live_graph_block_passes(tmp_path):
    block = live_block()
    assert "ROS_DOMAIN_ID=7" in block
    script = "set -e\nset -m\n" + block.replace("ROS_DOMAIN_ID=7", f"ROS_DOMAIN_ID={DOMAIN_ID}")
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"}
    result = subprocess.run(
        ["bash", "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert re.search(r"^recorded \d+ messages on 5 topics", result.stdout, re.M), result.stdout
    report = (tmp_path / "run1_report" / "report.md").read_text()
    assert "from the compass's recorded start" in report
    assert "**PASSED**" in report

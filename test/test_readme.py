"""The README documents every node parameter, topic and command (a guard against drift)."""

import argparse
from pathlib import Path

import pytest

from gyrocompass_sim.cli import build_parser

README = (Path(__file__).resolve().parent.parent / "README.md").read_text(encoding="utf-8")


def test_every_cli_subcommand_and_flag_is_documented():
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, command in sub.choices.items():
        assert f"gyrocompass-sim {name}" in README or f"**{name}**" in README, name
        for action in command._actions:
            for flag in action.option_strings:
                if flag.startswith("--") and flag != "--help":
                    assert flag in README, f"{name} {flag}"


def test_every_node_parameter_is_documented():
    from gyrocompass_sim.sensor.config import SPECS

    for spec in SPECS:
        assert f"`{spec.name}`" in README, spec.name


def test_every_ship_motion_parameter_and_topic_is_documented():
    pytest.importorskip("rclpy")
    from gyrocompass_sim.ros.ship_motion_node import SHIP_PARAMETERS

    for name, *_ in SHIP_PARAMETERS:
        assert f"`{name}`" in README, name
    for topic in (
        "`fix`",
        "`vel`",
        "`odom`",
        "`heading`",
        "`heading/deviation`",
        "`heading/true`",
        "`diagnostics`",
    ):
        assert topic in README, topic

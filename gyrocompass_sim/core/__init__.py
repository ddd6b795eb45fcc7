"""ROS-free physics core of gyrocompass_sim (Roitenberg 1964; see PHYSICS.md).

Everything is SI with angles in radians. Nothing here imports rclpy.
"""

from .dynamics import ModelConstants, rates, rates_absolute, rates_from_frame, velocity_frame
from .equilibrium import (
    Equilibrium,
    NoEquilibriumError,
    absolute_speed,
    deviations,
    equilibrium,
    housing_equilibrium,
    steady_start,
    velocity_deviation,
    wrap_angle,
    zero_start,
)
from .integrate import (
    MonteCarloResult,
    RealTimeStepper,
    SimulationResult,
    check_torque_psd,
    monte_carlo,
    simulate,
)
from .linear import FixedFoundation, fixed_foundation, reference_motion, variational_rates
from .motion import (
    Circulation,
    Leg,
    LegSequence,
    MotionInput,
    Scenario,
    SteadyCourse,
    course_change,
    motion_input,
    speed_change,
)
from .params import (
    CompassParameters,
    EarthConstants,
    ParameterError,
    design_epsilon,
    preset,
    resolve,
    roitenberg1964,
    space,
)

__all__ = [
    "Circulation",
    "CompassParameters",
    "EarthConstants",
    "Equilibrium",
    "FixedFoundation",
    "Leg",
    "LegSequence",
    "ModelConstants",
    "MonteCarloResult",
    "MotionInput",
    "NoEquilibriumError",
    "ParameterError",
    "RealTimeStepper",
    "Scenario",
    "SimulationResult",
    "SteadyCourse",
    "absolute_speed",
    "check_torque_psd",
    "course_change",
    "design_epsilon",
    "deviations",
    "equilibrium",
    "fixed_foundation",
    "housing_equilibrium",
    "monte_carlo",
    "motion_input",
    "preset",
    "rates",
    "rates_absolute",
    "rates_from_frame",
    "reference_motion",
    "resolve",
    "roitenberg1964",
    "simulate",
    "space",
    "speed_change",
    "steady_start",
    "variational_rates",
    "velocity_deviation",
    "velocity_frame",
    "wrap_angle",
    "zero_start",
]

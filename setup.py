"""Build script: one setup.py serves colcon (ament_python) and pip."""

from glob import glob

from setuptools import find_packages, setup

package_name = "gyrocompass_sim"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "bench"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
        ("share/" + package_name + "/config/sweeps", glob("config/sweeps/*.yaml")),
    ],
    package_data={package_name: ["config/*.yaml"]},
    include_package_data=True,
    install_requires=["setuptools", "numpy", "scipy", "pyyaml"],
    zip_safe=True,
    maintainer="gyrocompass_sim developers",
    maintainer_email="dev@gyrocompass-sim.invalid",
    description="Physics-based marine two-rotor gyrocompass simulator (Roitenberg 1964).",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "gyrocompass-sim = gyrocompass_sim.cli:main",
            "gyrocompass_node = gyrocompass_sim.ros.gyrocompass_node:main",
            "ship_motion_node = gyrocompass_sim.ros.ship_motion_node:main",
        ],
    },
)

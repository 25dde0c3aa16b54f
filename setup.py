"""Build script for pip and for colcon (ament_python).

One distribution holds two ROS 2 packages, ``gear_vibration_sim`` (simulator) and ``gear_monitor``
(crack monitor, recorder, player). Both are registered in the ament index, and their node
executables are installed as ``<prefix>/lib/<package>/<name>``, where ``ros2 run`` looks for them.
pip users get the same programs as console scripts (``gear-sim``, ``gear-monitor``).
"""

from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

# Resolved: colcon --symlink-install runs a symlink to this file from its build directory.
README = Path(__file__).resolve().with_name("README.md")

ROS_PACKAGES = ("gear_vibration_sim", "gear_monitor")

setup(
    name="gear_vibration_sim",
    version="0.1.0",
    description="Spur-gear crack-vibration simulator and monitor for ROS 2 (after Ren et al. 2022)",
    long_description=README.read_text(encoding="utf-8"),
    long_description_content_type="text/markdown",
    license="Apache-2.0",
    python_requires=">=3.10",
    packages=find_packages(include=["gear_vibration_sim", "gear_vibration_sim.*",
                                    "gear_monitor", "gear_monitor.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages",
         ["resource/gear_vibration_sim", "resource/gear_monitor"]),
        ("share/gear_vibration_sim", ["package.xml"]),
        ("share/gear_monitor", ["resource/gear_monitor.package.xml"]),
        # Each package's share holds its own configuration (the gear pairs belong to the simulator).
        ("share/gear_vibration_sim/config", ["config/paper_table2.yaml", "config/sim.yaml"]),
        ("share/gear_vibration_sim/config/scenarios", ["config/scenarios/smoke.yaml"]),
        ("share/gear_monitor/config", ["config/monitor.yaml", "config/foxglove_layout.json"]),
    ] + [(f"lib/{package}", sorted(glob(f"ros2_executables/{package}/*")))
         for package in ROS_PACKAGES if glob(f"ros2_executables/{package}/*")],
    install_requires=[
        "numpy>=1.24",
        "scipy>=1.10",
        "PyYAML>=6",
        "mcap>=1.1",
        "numba>=0.58",
        "ros-jazzy-rclpy[fastrtps]>=7.1.4",       # rclpy.experimental.EventsExecutor
        "ros-jazzy-common-interfaces",
        "aiohttp>=3.9",
    ],
    extras_require={
        "plot": ["matplotlib>=3.6"],
        "cluster": ["distributed>=2024.1"],
        "test": ["pytest>=7", "pytest-xdist>=3", "rosbags>=0.9", "mcap-ros2-support>=0.5",
                 "matplotlib>=3.6", "colcon-core", "colcon-ros", "playwright>=1.40",
                 "distributed>=2024.1"],
    },
    entry_points={
        "console_scripts": [
            "gear-sim = gear_vibration_sim.cli.console:main",
            "gear-monitor = gear_monitor.cli.console:main",
        ],
    },
    # The dashboard's page and its vendored chart library are served from the installed package.
    package_data={"gear_monitor.dashboard": ["static/*.*", "static/vendor/uplot/*"]},
    zip_safe=False,
)

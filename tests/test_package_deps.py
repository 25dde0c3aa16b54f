"""``package.xml`` (both packages) lists every runtime dependency (issue 17: numba and mcap were
missing): each ROS package the code imports, each pip requirement by its rosdep key, or, for a
requirement without one, by name in a comment saying how to install it."""

from __future__ import annotations

import ast
import re
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
MANIFESTS = [REPO / "package.xml", REPO / "resource" / "gear_monitor.package.xml"]
#: rosdep keys of the pip requirements (rosdistro rosdep/python.yaml); None: no key exists.
ROSDEP_KEYS = {"numpy": "python3-numpy", "scipy": "python3-scipy", "PyYAML": "python3-yaml",
               "numba": "python3-numba", "aiohttp": "python3-aiohttp", "mcap": None}
#: Imported top-level modules that are ROS packages (message packages and client library).
ROS_MODULE = re.compile(r"^(rclpy|builtin_interfaces|rcl_interfaces|\w+_msgs)$")


def install_requires() -> list[str]:
    tree = ast.parse((REPO / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == "install_requires":
            return [re.split(r"[<>=\[ ]", ast.literal_eval(item))[0] for item in node.value.elts]
    raise AssertionError("setup.py has no install_requires")


def imported_ros_packages() -> set[str]:
    found = set()
    for package in ("gear_vibration_sim", "gear_monitor"):
        for path in (REPO / package).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                names = ([node.module] if isinstance(node, ast.ImportFrom) and node.module and not node.level
                         else [a.name for a in node.names] if isinstance(node, ast.Import) else [])
                found.update(n.split(".")[0] for n in names if ROS_MODULE.match(n.split(".")[0]))
    return found


@pytest.mark.parametrize("manifest", MANIFESTS, ids=lambda p: p.name)
def test_every_runtime_dependency_is_declared(manifest):
    text = manifest.read_text()
    depends = {element.text for element in ElementTree.parse(manifest).getroot().iter("exec_depend")}
    comments = " ".join(re.findall(r"<!--(.*?)-->", text, re.S))
    for requirement in install_requires():
        if requirement.startswith("ros-"):          # the ROS wheels: rclpy and the messages
            continue
        assert requirement in ROSDEP_KEYS, f"{requirement}: add its rosdep key to ROSDEP_KEYS"
        key = ROSDEP_KEYS[requirement]
        if key is None:
            assert f"pip install '{requirement}" in comments, (manifest, requirement)
        else:
            assert key in depends, (manifest, requirement, key)
    missing = imported_ros_packages() - depends
    assert not missing, (manifest, missing)

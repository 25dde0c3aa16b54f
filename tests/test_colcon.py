"""The package built by colcon runs the way ``ros2 run gear_vibration_sim sim`` starts it.

The repository's files (tracked and untracked-but-not-ignored, as a fresh checkout with the work in
progress would have them) are copied to a temporary source space and built with the venv's
colcon, plain and with ``--symlink-install``. The executable is then found as ``ros2 run`` finds
it: the first ``AMENT_PREFIX_PATH`` prefix that has the package in its ament index
(``ament_index_python.get_package_prefix``), then ``<prefix>/lib/gear_vibration_sim/sim``,
which must be executable. It is started directly (``ros2 run`` executes the file) in the
environment the install's ``local_setup.sh`` gives, with the venv prefix appended to
``AMENT_PREFIX_PATH`` for the ROS wheels' packages; another process receives its blocks.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from ros_harness import RosProcess, TopicRecorder, ros_environment

REPO = Path(__file__).resolve().parent.parent
PACKAGE = "gear_vibration_sim"


def _repository_files() -> list[str]:
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("needs a git checkout to know the package's files")
    listed = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
                            cwd=REPO, check=True, capture_output=True).stdout.decode()
    return [name for name in listed.split("\0") if name and (REPO / name).is_file()]


def _setup_environment(install_base: Path) -> dict[str, str]:
    """The environment after ``. install/local_setup.sh`` in this (venv) environment."""
    env = dict(os.environ)
    # As in an activated venv: the shebang's python3 is the venv's, which has rclpy.
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    dumped = subprocess.run(["bash", "-c", f". '{install_base}/local_setup.sh' && env -0"],
                            env=env, check=True, capture_output=True).stdout.decode()
    env = dict(line.split("=", 1) for line in dumped.split("\0") if "=" in line)
    env["AMENT_PREFIX_PATH"] = f"{env['AMENT_PREFIX_PATH']}{os.pathsep}{sys.prefix}"
    return env


@pytest.fixture(scope="module", params=["plain", "symlink-install"])
def colcon_install(request, tmp_path_factory):
    """(install prefix of the package, environment of the install) for each build mode."""
    root = tmp_path_factory.mktemp(f"colcon_{request.param}")
    source = root / "src"
    for name in _repository_files():
        target = source / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / name, target)           # keeps the executable bits
    command = [sys.executable, "-m", "colcon", "--log-base", str(root / "log"), "build",
               "--base-paths", str(source), "--build-base", str(root / "build"),
               "--install-base", str(root / "install")]
    if request.param == "symlink-install":
        command.append("--symlink-install")
    built = subprocess.run(command, cwd=root, capture_output=True, text=True, timeout=300)
    assert built.returncode == 0, built.stdout + built.stderr
    env = _setup_environment(root / "install")
    if request.param == "symlink-install":
        _reuse_compiled_kernels(env, root)
    return root, env


def _reuse_compiled_kernels(env: dict[str, str], cwd: Path) -> None:
    """Give the install the numba cache this checkout already holds (if any), so that only the
    plain build pays for a fresh install's compilation (half a minute on a busy machine).

    numba keys its cache by the source file's modification time and size and by the code's
    hash; ``shutil.copy2`` kept the times, so a cache that does not fit is recompiled, not used.
    """
    kernel = Path(_in_environment(env, f"import {PACKAGE}.numerics.kernel as k; print(k.__file__)", cwd))
    cached = sorted((REPO / "gear_vibration_sim" / "numerics" / "__pycache__").glob("kernel.*.nb[ic]"))
    target = kernel.parent / "__pycache__"
    target.mkdir(exist_ok=True)
    for path in cached:
        shutil.copy2(path, target / path.name)


def _in_environment(env: dict[str, str], code: str, cwd: Path) -> str:
    """Output of Python ``code`` run in ``env`` from ``cwd`` (not from the repository, whose
    package ``python -c`` would import from the working directory)."""
    return subprocess.run([sys.executable, "-c", code], env=env, cwd=cwd, check=True,
                          capture_output=True, text=True).stdout.strip()


@pytest.mark.ros
@pytest.mark.slow
def test_ros2_run_finds_the_executable_config_and_manifest_of_the_install(colcon_install):
    root, env = colcon_install
    prefix = Path(_in_environment(env, "from ament_index_python.packages import get_package_prefix; "
                                       f"print(get_package_prefix('{PACKAGE}'))", root))
    assert prefix == root / "install" / PACKAGE
    executable = prefix / "lib" / PACKAGE / "sim"
    assert executable.is_file() and os.access(executable, os.X_OK)
    share = prefix / "share" / PACKAGE
    assert {p.name for p in (share / "config").glob("*.yaml")} == {"paper_table2.yaml", "sim.yaml"}
    monitor_share = root / "install" / PACKAGE / "share" / "gear_monitor"
    assert (monitor_share / "config" / "monitor.yaml").is_file()
    assert (share / "package.xml").is_file()
    # The node's code comes from the build, not from the repository the tests run in.
    module = Path(_in_environment(env, f"import {PACKAGE}; print({PACKAGE}.__file__)", root))
    assert root in module.parents and REPO not in module.parents


@pytest.mark.ros
@pytest.mark.slow
def test_installed_node_publishes_blocks_and_stops_on_sigint(colcon_install):
    root, env = colcon_install
    prefix = root / "install" / PACKAGE
    namespace = f"/colcon_{root.name.replace('-', '_')}"
    topic = f"{namespace}/vibration/block"
    with TopicRecorder({topic: "sensor_msgs/msg/PointCloud2"}) as recorder:
        node = RosProcess([str(prefix / "lib" / PACKAGE / "sim"), "--ros-args", "-r", f"__ns:={namespace}",
                           "--params-file", str(prefix / "share" / PACKAGE / "config" / "sim.yaml")],
                          ros_environment(env))
        try:
            # The plain install compiles the numba kernels first: slow on a busy machine.
            recorder.wait_for(topic, 5, timeout_s=180.0)
        finally:
            exit_code = node.stop(signal.SIGINT)
            stderr = node.stderr
            node.close()
    assert exit_code == 0 and "Traceback" not in stderr, stderr

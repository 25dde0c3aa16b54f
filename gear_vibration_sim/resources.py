"""Where the installed configuration files are.

The YAML files live in the repository's ``config/``; ``setup.py`` installs them under
``<prefix>/share/gear_vibration_sim/config`` (colcon and pip alike).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from .errors import ConfigFileError

PACKAGE = "gear_vibration_sim"


def config_dirs() -> list[Path]:
    """Candidate config directories, most specific first."""
    dirs = [Path(__file__).resolve().parent.parent / "config"]  # source checkout / editable install
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / "share" / PACKAGE / "config")
    dirs.append(Path(sys.prefix) / "share" / PACKAGE / "config")
    return dirs


def config_path(name: str) -> Path:
    """Path of the installed config file ``name`` (e.g. ``"paper_table2.yaml"``)."""
    for directory in config_dirs():
        candidate = directory / name
        if candidate.is_file():
            return candidate
    searched = ", ".join(str(d) for d in config_dirs())
    raise ConfigFileError(f"config file {name!r} not found (searched {searched})")

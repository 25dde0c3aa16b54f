"""Reading the project's YAML configuration files safely.

A configuration file is small (a gear pair is about 1 kB), so anything that is not a regular file
of at most :data:`MAX_CONFIG_BYTES` is refused before it is read: a FIFO, ``/dev/zero`` or a huge
file would otherwise hang the reader or exhaust memory. The text must be UTF-8, and a key given
twice in one mapping is an error (PyYAML would silently keep the last one).
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path
from typing import Any

import yaml

from gear_vibration_sim.errors import ConfigFileError

#: Largest configuration file read, bytes.
MAX_CONFIG_BYTES = 1 << 20


class _Loader(yaml.SafeLoader):
    """Safe YAML loader that refuses duplicate keys and also reads ``6.7e8`` (no dot, no exponent
    sign) as a float, as YAML 1.2 does; PyYAML's YAML 1.1 rules would make it a string."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            if key in seen:
                raise ConfigFileError(
                    f"line {key_node.start_mark.line + 1}: key {key!r} given twice (first on line "
                    f"{seen[key]}); give each key once")
            seen[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)(?:[eE][-+]?[0-9]+)?$"
               r"|^[-+]?\.(?:inf|Inf|INF)$|^\.(?:nan|NaN|NAN)$"),
    list("-+0123456789."))


def read_yaml(path: str | os.PathLike, what: str) -> Any:
    """The YAML document in ``path``, checked as the module docstring says.

    Parameters
    ----------
    path : path-like
    what : str
        What the file is, for the messages (``"gear config"``, ``"scenario"``).

    Raises
    ------
    ConfigFileError
        One line naming the file and what is wrong with it.
    """
    path = Path(path)
    try:
        with open(path, "rb", opener=lambda p, flags: os.open(p, flags | os.O_NONBLOCK)) as file:
            info = os.fstat(file.fileno())
            if not stat.S_ISREG(info.st_mode):
                raise ConfigFileError(f"{what} {str(path)!r} is not a regular file")
            if info.st_size > MAX_CONFIG_BYTES:
                raise ConfigFileError(f"{what} {str(path)!r} is {info.st_size} bytes; allowed at "
                                      f"most {MAX_CONFIG_BYTES} bytes")
            raw = file.read(MAX_CONFIG_BYTES + 1)
    except OSError as exc:
        raise ConfigFileError(f"cannot read {what} {str(path)!r}: {exc.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigFileError(f"{path}: not UTF-8 text (byte {exc.start} is {raw[exc.start]:#04x})"
                              ) from None
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass
    except ConfigFileError as exc:
        raise ConfigFileError(f"{path}: {exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigFileError(f"{path}: not valid YAML: {' '.join(str(exc).split())}") from None

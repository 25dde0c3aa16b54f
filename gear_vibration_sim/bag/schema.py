"""Message types and their definitions as rosbag2 stores them in MCAP schemas.

A schema is named ``pkg/msg/Type``, encoded ``ros2msg``; its text is the type's installed ``.msg``
file followed by every dependency (depth-first, sorted, each once), each after a line of 80 ``=``
and ``MSG: pkg/Type`` (:func:`ros2msg_schema`). ``topic_type_hash`` is the RIHS01 hash of the
installed ``<Type>.json`` (:func:`type_hash`).
"""


from __future__ import annotations

import importlib
import json
import os
import re
import sys
from pathlib import Path

from .errors import MessageTypeError

_DEFINITION_DELIMITER = "=" * 80 + "\n"


TYPE_NAME_PATTERN = re.compile(r"([A-Za-z][A-Za-z0-9_]*)/msg/([A-Za-z][A-Za-z0-9_]*)")
#: First token of a .msg field line: the type, with an optional array suffix (as rosbag2 parses it).
_FIELD_TYPE = re.compile(r"([A-Za-z0-9_/]+)(?:\[[^\]]*\])?")
_PRIMITIVE_TYPES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring"})


def message_class(type_name: str) -> type:
    """The rclpy class of ``pkg/msg/Type``, imported from the installed package ``pkg.msg``.

    Raises
    ------
    MessageTypeError
        If the name is not ``pkg/msg/Type`` or the type is not installed.
    """
    package, name = _split_type_name(type_name)
    try:
        return getattr(importlib.import_module(f"{package}.msg"), name)
    except (ImportError, AttributeError):
        raise MessageTypeError(
            f"message type {type_name} is not installed (no Python class {package}.msg.{name})"
        ) from None


def message_type_name(msg_class: type) -> str:
    """``pkg/msg/Type`` of an rclpy message class, from its module ``pkg.msg._type``."""
    parts = msg_class.__module__.split(".")
    if len(parts) < 2 or parts[1] != "msg":
        raise MessageTypeError(f"{msg_class!r} is not an rclpy message class")
    return f"{parts[0]}/msg/{msg_class.__name__}"


def ros2msg_schema(type_name: str) -> str:
    """The ``ros2msg`` schema text of a type, assembled as rosbag2 does.

    The type's ``.msg`` text; then, depth first, for each dependency in sorted order and only the
    first time it is met: a newline, 80 ``=``, ``MSG: <dependency as the field spells it>`` (the
    package is added to an unqualified type) and the dependency's text.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type``.

    Raises
    ------
    MessageTypeError
        If a ``.msg`` file cannot be found (searched: ``AMENT_PREFIX_PATH``, ``sys.prefix`` and
        the prefix the package's Python module is installed in).
    """
    package, name = _split_type_name(type_name)
    seen: set[str] = set()

    def with_dependencies(package: str, name: str) -> str:
        text = _interface_file(package, name, ".msg").read_text(encoding="utf-8")
        parts = [text]
        for dependency in sorted(_msg_dependencies(text, package)):
            if dependency not in seen:
                seen.add(dependency)
                dependency_package, dependency_name = _split_field_type(dependency)
                parts += ["\n", _DEFINITION_DELIMITER, f"MSG: {dependency}\n",
                          with_dependencies(dependency_package, dependency_name)]
        return "".join(parts)

    return with_dependencies(package, name)


def type_hash(type_name: str) -> str:
    """The ``RIHS01_...`` hash of a type from its installed ``<Type>.json``, or ``""`` if absent."""
    package, name = _split_type_name(type_name)
    try:
        path = _interface_file(package, name, ".json")
    except MessageTypeError:
        return ""
    for entry in json.loads(path.read_text(encoding="utf-8")).get("type_hashes", []):
        if entry.get("type_name") == type_name:
            return entry.get("hash_string", "")
    return ""


def _split_type_name(type_name: str) -> tuple[str, str]:
    match = TYPE_NAME_PATTERN.fullmatch(type_name) if isinstance(type_name, str) else None
    if match is None:
        raise MessageTypeError(
            f"message type name {type_name!r} is not of the form pkg/msg/Type "
            f"(e.g. sensor_msgs/msg/PointCloud2)")
    return match.group(1), match.group(2)


def _split_field_type(field_type: str) -> tuple[str, str]:
    """``pkg/Type`` or ``pkg/msg/Type`` as written in a .msg file -> (package, Type)."""
    parts = field_type.split("/")
    if len(parts) == 2 or (len(parts) == 3 and parts[1] == "msg"):
        return parts[0], parts[-1]
    raise MessageTypeError(f"field type {field_type!r} is not pkg/Type")


def _msg_dependencies(text: str, package: str) -> set[str]:
    """Non-primitive field types of a .msg text, qualified with ``package`` when unqualified."""
    dependencies = set()
    for line in text.splitlines():
        tokens = line.split()
        match = _FIELD_TYPE.fullmatch(tokens[0]) if len(tokens) >= 2 else None
        if match is None or match.group(1) in _PRIMITIVE_TYPES:
            continue  # blank, comment, bounded string or primitive
        field_type = match.group(1)
        dependencies.add(field_type if "/" in field_type else f"{package}/{field_type}")
    return dependencies


def _interface_file(package: str, name: str, suffix: str) -> Path:
    """``<prefix>/share/<package>/msg/<name><suffix>`` in the first prefix that has it."""
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(Path(sys.prefix))
    try:
        module_dir = Path(next(iter(importlib.import_module(package).__path__)))
        # <prefix>/lib/pythonX.Y/site-packages/<package>: pip wheels, colcon and apt alike
        prefixes.append(module_dir.resolve().parents[3])
    except (ImportError, StopIteration, IndexError):
        pass
    candidates = [prefix / "share" / package / "msg" / f"{name}{suffix}" for prefix in prefixes]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise MessageTypeError(
        f"definition of {package}/msg/{name} not found; searched "
        f"{', '.join(str(c) for c in candidates)}")

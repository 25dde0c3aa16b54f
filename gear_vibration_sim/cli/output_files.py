"""Output files of the command lines: checked before any work, written whole or not at all.

Every command that writes a file named on its command line (``--csv``, ``--out``, ``--plot``)
checks the name first (:func:`check_output_path`: its folder exists, it is not a folder, it is not
replaced without ``--overwrite``), so a bad name costs no computation, and writes through
:func:`atomic_output`: into a temporary file beside it, renamed onto the name only when complete,
so that a full disk or an error leaves neither a partial file nor a lost old one. Either failure is
one :class:`~gear_vibration_sim.errors.GearSimError` line naming the option and the file.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Iterator

from gear_vibration_sim.errors import GearSimError


def _describe(error: OSError) -> str:
    return error.strerror or str(error)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_output_path(option: str, path: Path, overwrite: bool | None = None) -> Path:
    """Refuse an output name that cannot be written, before anything is computed.

    Parameters
    ----------
    option : str
        The option as the user typed it (``--csv``), for the message.
    path : Path
    overwrite : bool or None
        Whether an existing file may be replaced; ``None``: the command always replaces (its
        option has no ``--overwrite``).

    Raises
    ------
    GearSimError
        The folder does not exist or is not a folder, the name is a folder or not a regular
        file, or the file exists and ``overwrite`` is false.
    """
    path = Path(path)
    parent = path.parent
    if not parent.exists():
        raise GearSimError(f"{option} {path}: the folder {parent} does not exist")
    if not parent.is_dir():
        raise GearSimError(f"{option} {path}: {parent} is not a folder")
    if path.is_dir():
        raise GearSimError(f"{option} {path}: is a folder; give a file name")
    if path.exists() or path.is_symlink():
        if not path.is_file():
            raise GearSimError(f"{option} {path}: is not a regular file (a FIFO, socket or device)")
        if overwrite is False:
            raise GearSimError(f"{option} {path}: the file exists; add --overwrite to replace it")
    if not os.access(parent, os.W_OK):
        raise GearSimError(f"{option} {path}: the folder {parent} is not writable")
    return path


@contextlib.contextmanager
def atomic_output(option: str, path: Path) -> Iterator[Path]:
    """Yield a temporary name beside ``path`` to write to; rename it onto ``path`` on success.

    The temporary name keeps the suffix of ``path`` (writers that add a missing suffix, such as
    numpy's and matplotlib's, keep it as given). On any exception the temporary file is removed;
    an ``OSError`` (disk full, permission) becomes one :class:`GearSimError` line.
    """
    path = Path(path)
    try:
        descriptor, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.",
                                            suffix=path.suffix or ".tmp")
    except OSError as error:
        raise GearSimError(f"{option} {path}: cannot write: {_describe(error)}") from None
    os.close(descriptor)
    temporary = Path(name)
    try:
        os.chmod(temporary, 0o666 & ~_umask())  # mkstemp's 0600 would end up on the output
        yield temporary
        os.replace(temporary, path)
    except OSError as error:
        temporary.unlink(missing_ok=True)
        raise GearSimError(f"{option} {path}: cannot write: {_describe(error)}") from None
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise

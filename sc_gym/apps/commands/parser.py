"""The one argument-error parser of every command: ``sc-gym <command>`` (``sc_gym.apps.cli``) and
each command module's own ``main(argv)`` (``python -m agents.train`` ...).  A usage error is one
line, ``<prog>: error: <message> (see '<prog> --help')``, exit code 2; so is a
:class:`~sc_gym.physics.params.ConfigError` that a command raises."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Callable, Optional

from sc_gym.physics.params import ConfigError

__all__ = ["OneLineErrorParser", "command_main", "int_at_least", "path_text", "check_out_folder"]


class OneLineErrorParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line: ``<prog>: error: <message> (see ...)``."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def command_main(prog: str, description: str, add_arguments: Callable, run: Callable,
                 argv: Optional[list] = None) -> int:
    """Parse ``argv`` with the command's options and run it; returns the exit code."""
    parser = OneLineErrorParser(prog=prog, description=description)
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except ConfigError as exc:
        parser.error(str(exc))


def int_at_least(low: int):
    """An argparse ``type``: a whole number >= ``low``, or the usage error
    ``argument --x: -1: must be a whole number >= 1`` (checked at parse time, before any work)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: must be a whole number >= {low}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"{value}: must be a whole number >= {low}")
        return value

    parse.__name__ = f"whole number >= {low}"
    return parse


#: the file system's limits (Linux: NAME_MAX, PATH_MAX), beyond which a path is an OS error
_NAME_MAX, _PATH_MAX = 255, 4096


def path_text(text: str) -> str:
    """An argparse ``type`` for a path: any text but the empty one (``--out ''`` would be the current
    folder, ``--config ''`` the folder ``.``), refused at parse time as ``argument --out: '': ...``."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"{text!r}: an empty path; give a file or folder name")
    if "\0" in text:
        raise argparse.ArgumentTypeError(f"{text!r}: a path cannot hold a NUL character")
    raw = os.fsencode(text)
    if len(raw) >= _PATH_MAX or any(len(part) > _NAME_MAX for part in raw.split(b"/")):
        raise argparse.ArgumentTypeError(f"{text[:40]!r}...: too long a path (at most {_NAME_MAX} bytes a name, "
                                         f"{_PATH_MAX - 1} in all)")
    return text


path_text.__name__ = "path"


def _creatable(option: str, path: Path) -> None:
    """``path`` does not exist: its nearest existing ancestor must be a folder this process can write."""
    parent = Path(os.path.abspath(path)).parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise ConfigError(f"{option} {path}: cannot be created: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"{option} {path}: cannot be created: {parent} is not writable")


def check_out_folder(option: str, out, writes: str = "its outputs") -> None:
    """An output folder (docs/architecture.md, "Bad input"): an existing folder this process can
    write into, or a path it can create; checked before any work, so a refused run writes nothing.

    Raises
    ------
    ConfigError
        ``--out X: is a file, not a folder ...``, ``... is not writable``, ``... cannot be created: P is a file``.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{option} {out}: is a file, not a folder (the run writes {writes} into a folder)")
    if os.path.islink(out) and not out.exists():  # mkdir would fail on it after the work
        raise ConfigError(f"{option} {out}: is a broken or looping symbolic link, not a folder")
    if out.is_dir():
        if not os.access(out, os.W_OK | os.X_OK):
            raise ConfigError(f"{option} {out}: the folder is not writable")
        return
    _creatable(option, out)


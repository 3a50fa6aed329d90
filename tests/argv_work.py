"""The working folder the command tests run in (tests/test_cli_table.py, tests/test_fuzz_commands.py):
the paths an argument may name, the placeholders that stand for them in an argv, and a snapshot of
the folder to show that a refused command wrote nothing."""

from __future__ import annotations

import os
from pathlib import Path


def make_paths(work: Path) -> None:
    """A text file, a folder holding a previous output, and a link to itself, in ``work``."""
    (work / "afile").write_text("hi\n")
    (work / "adir").mkdir()
    (work / "adir" / "old.txt").write_text("previous output\n")
    (work / "loop").symlink_to(work / "loop")


def expand(argv, work: Path, extra: dict = None):
    """``argv`` with the placeholders ``{file}``, ``{dir}``, ``{absent}``, ``{under}`` (a path under
    a file), ``{loop}`` and those of ``extra`` (placeholder -> name in ``work``) made paths in ``work``."""
    subs = {"{file}": work / "afile", "{dir}": work / "adir", "{absent}": work / "absent" / "x",
            "{under}": work / "afile" / "sub" / "x", "{loop}": work / "loop"}
    subs.update({k: work / v for k, v in (extra or {}).items()})
    out = []
    for a in argv:
        for k, v in subs.items():
            a = a.replace(k, str(v))
        out.append(a)
    return out


def snapshot(folder: Path) -> dict:
    """Every path under ``folder``: relative path -> its bytes (None for a folder, the target for a link)."""
    return {str(p.relative_to(folder)): (os.readlink(p) if p.is_symlink() else None if p.is_dir() else p.read_bytes())
            for p in sorted(folder.rglob("*"))}

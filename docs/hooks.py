"""MkDocs hook (mkdocs.yml ``hooks:``): serve the figures under ``results/`` with the site.

The jobs write their figures into ``results/`` (``make evaluate`` -> ``results/eval/*.png``, the
FE cross-check -> ``results/fidelity/``), so the pages link them where they are, as
``../results/...`` (a path that also works when a page is read on its own in the repository).
This hook adds those images to the site under ``results/`` and rewrites the pages' ``../results/``
links to it, so nothing is copied into ``docs/`` and nothing goes stale.
"""

from __future__ import annotations

import posixpath
from pathlib import Path

from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
SUFFIXES = {".png", ".gif", ".svg"}


def on_files(files, config):
    for path in sorted(RESULTS.rglob("*")):
        if path.suffix.lower() in SUFFIXES and path.is_file():
            uri = "results/" + path.relative_to(RESULTS).as_posix()
            files.append(File.generated(config, uri, abs_src_path=str(path)))
    return files


def on_page_markdown(markdown, page, config, files):
    depth = posixpath.dirname(page.file.src_uri).count("/") + (1 if "/" in page.file.src_uri else 0)
    repo_form = "../" * (depth + 1) + "results/"
    site_form = "../" * depth + "results/"
    return markdown.replace("](" + repo_form, "](" + site_form)

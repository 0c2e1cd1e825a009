"""The repository stands alone: no file points at notes that live outside it."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# Files a user gets with a clone; generated and vendored trees are not ours to check.
_SKIP = {".git", ".venv", "node_modules", "__pycache__", ".mypy_cache", ".ruff_cache"}
_SUFFIXES = {".py", ".md", ".toml", ".txt", ".html", ".js", ".css", ".cfg", ".yml", ".yaml", ""}
# Built from parts so that this file does not match itself.
_OUTSIDE = re.compile("design" + r"\.md|\.\./" + "shared|/work/" + "shared")


def _repo_files() -> list[Path]:
    files = []
    for path in ROOT.rglob("*"):
        rel = path.relative_to(ROOT)
        if any(part in _SKIP or part.endswith(".egg-info") for part in rel.parts):
            continue
        if path.is_file() and path.suffix in _SUFFIXES:
            files.append(path)
    return files


def test_no_file_cites_notes_outside_the_repository() -> None:
    files = _repo_files()
    assert any(f.name == "paper.md" for f in files)  # the walk did find the docs
    hits = [
        f"{path.relative_to(ROOT)}:{n}"
        for path in files
        for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1)
        if _OUTSIDE.search(line)
    ]
    assert hits == []


def test_relative_links_in_docs_resolve() -> None:
    link = re.compile(r"\]\(([^)#:\s]+\.md)(#[^)]*)?\)")
    broken = [
        f"{doc.relative_to(ROOT)} -> {target}"
        for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
        for target, _ in link.findall(doc.read_text())
        if not (doc.parent / target).is_file()
    ]
    assert broken == []

"""Every document the repository cites exists, and so does every cited section.

Scans the tracked text files (source, scenarios, tests, docs, README) for references to markdown
documents (``docs/model.md``, ``README.md``, ``[text](performance.md)``) and for section citations
(``docs/model.md section 6``, ``sections 2-3``) and README sections (``README "Two commands"``: a
README heading must start with the quoted text). A reference resolves against the repository root or
the citing file's directory; a section N must be a ``## N.`` heading of that document. Names of
files that sasa *writes* (``report.md``, ``stability.md``, the cross-check ``ReadMe.md``) are not
references.
"""
from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# documents sasa writes into an output directory (not part of the repository); results/... too
WRITTEN = {"report.md", "stability.md", "ReadMe.md"}
SKIP_SUFFIXES = {".fmu", ".png", ".so", ".zip", ".ssp", ".pdf"}

REF = re.compile(r"(?<![\w./<>-])((?:[\w.-]+/)*[\w-]+\.md)(?![\w/])"
                 r"(?:\s+(sections?)\s+(\d+)(?:\s*(?:-|to|and)\s*(\d+))?)?")


def repo_files(root: Path) -> list[Path]:
    """Tracked and untracked (not ignored) files of the git work tree at root; all files if no git."""
    try:
        out = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"],
                             cwd=root, capture_output=True, text=True, check=True).stdout
        files = [root / line for line in out.splitlines() if line]
    except (OSError, subprocess.CalledProcessError):
        files = [p for p in root.rglob("*") if p.is_file()]
    return [p for p in files if p.is_file() and p.suffix not in SKIP_SUFFIXES]


README_SECTION = re.compile(r'README\s+"([^"]+)"')


def headings(doc: Path) -> list[str]:
    """The text of every markdown heading of a document."""
    return [m.group(1).strip() for m in re.finditer(r"^#+\s+(.*)$", doc.read_text(), re.M)]


def sections(doc: Path) -> set[int]:
    """Numbers N of the ``## N.`` headings of a markdown document."""
    return {int(m.group(1)) for m in re.finditer(r"^##\s+(\d+)\.", doc.read_text(), re.M)}


def broken_references(root: Path) -> list[str]:
    """'file:line: problem' for every reference to a missing document or section under root."""
    problems = []
    for f in repo_files(root):
        if f.resolve() == Path(__file__).resolve():
            continue            # this file quotes broken references on purpose
        try:
            text = f.read_text()
        except (UnicodeDecodeError, OSError):
            continue
        for lineno, line in enumerate(text.splitlines(), 1):
            for m in README_SECTION.finditer(line):
                readme = root / "README.md"
                if readme.is_file() and not any(h.startswith(m.group(1)) for h in headings(readme)):
                    problems.append(f"{f.relative_to(root)}:{lineno}: README has no section {m.group(1)!r}")
            for m in REF.finditer(line):
                name = m.group(1)
                if name in WRITTEN or name.startswith(("self.", "DIR/", "OUT/", "results/")):
                    continue
                target = next((c for c in (root / name, f.parent / name) if c.is_file()), None)
                where = f"{f.relative_to(root)}:{lineno}"
                if target is None:
                    problems.append(f"{where}: {name} is not in the repository")
                    continue
                if m.group(3):
                    lo = int(m.group(3))
                    hi = int(m.group(4) or lo)
                    have = sections(target)
                    missing = [n for n in range(lo, hi + 1) if n not in have]
                    if missing:
                        problems.append(f"{where}: {name} has no section {missing} (it has {sorted(have)})")
    return problems


def test_every_cited_document_and_section_exists():
    problems = broken_references(ROOT)
    assert not problems, "\n".join(problems)


def test_the_code_cites_the_model_documentation():
    cites = [p for p in repo_files(ROOT) if p.suffix == ".py"
             and "docs/model.md section" in p.read_text(errors="ignore")]
    assert len(cites) >= 10, [str(p) for p in cites]


@pytest.mark.parametrize("text, expect", [
    ("see MODEL.md section 6", "MODEL.md is not in the repository"),
    ("see docs/model.md section 42", "has no section [42]"),
    ("see docs/model.md sections 2-3 and docs/nowhere.md", "docs/nowhere.md is not in the repository"),
    ('measured: README "Stiff-loop master"', "README has no section 'Stiff-loop master'"),
])
def test_a_reference_to_a_missing_document_is_found(tmp_path, text, expect):
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "model.md").write_text("# m\n\n## 1. a\n\n## 2. b\n\n## 3. c\n")
    (tmp_path / "README.md").write_text("# sasa\n\n## Two commands\n")
    (tmp_path / "code.py").write_text(f'"""{text}."""\n')
    problems = broken_references(tmp_path)
    assert any(expect in p for p in problems), problems


def test_written_outputs_and_good_references_pass(tmp_path):
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "model.md").write_text("# m\n\n## 1. a\n\n## 2. b\n")
    (tmp_path / "docs" / "other.md").write_text("[model](model.md), docs/model.md sections 1-2\n")
    (tmp_path / "README.md").write_text("# sasa\n\n## Two commands: make all\n")
    (tmp_path / "code.py").write_text('# writes DIR/report.md and stability.md; self.md = 1; README "Two commands"\n')
    assert broken_references(tmp_path) == []

"""Every document the repository cites exists, and so does every cited section.

Scans the tracked text files (source, scenarios, tests, docs, README) for references to markdown
documents (``docs/model.md``, ``README.md``, ``[text](components.md)``) and for section citations
(``docs/model.md section 6``, ``sections 2-3``) and README sections (``README "Two commands"``: a
README heading must start with the quoted text). A reference resolves against the repository root or
the citing file's directory; a section N must be a ``## N.`` heading of that document. Names of
files that sasa *writes* (``report.md``, ``stability.md``, the cross-check ``ReadMe.md``) are not
references.

Code, docstrings and comments cite repository files by path too (``scenarios/paper/x.toml``,
``tests/test_fmus.py``, ``benchmarks/bench_native.py``, ``sasa/stepper.py`` inside the package):
every such path in the code, the docs and the README must exist (a glob must match a file), and
nothing may cite a file outside the repository (the team's notes). The README, the user's guide,
stays at most 200 lines, and every ``make`` target it or a docs page names is a Makefile target.
"""
from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# documents sasa writes into an output directory (not part of the repository); results/... too
WRITTEN = {"report.md", "stability.md", "ReadMe.md", "matrix.md"}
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


README_SECTION = re.compile(r'README,?\s+"([^"]+)"')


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
    ('too small (README, "Sampling")', "README has no section 'Sampling'"),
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


# -- repository paths cited in code, docstrings, comments and docs --------------------------------

# the directories of the repository that are cited by path; ``sasa/...`` is the package, under fmu_src
TOP_DIRS = ("fmu_src", "docs", "scenarios", "studies", "tests", "benchmarks", "interop", "scripts")
PATH = re.compile(r"(?<![\w./<>${}-])((?:%s|sasa)/[\w./*<>{}$-]*)" % "|".join(TOP_DIRS))
# a path with one of these is a pattern or a name made at run time, not a file of the repository
PLACEHOLDER = re.compile(r"[<>{}$]|\.\.\.|\bDIR\b|\bOUT\b|\bNAME\b|\bFILE\b")
# the files the path check reads: code and documents, where a path names a file a reader opens
PATH_SCOPES = TOP_DIRS + ("README.md", "Makefile", ".ci")
# files outside the repository that the product must never cite
OUTSIDE = re.compile(r"\.\./shared\b|\bFMI-NOTES\b|\bARCHITECTURE\.md\b|(?<![\w/])MODEL\.md\b|/work/(?:shared|wt|main)\b")


def _exists(root: Path, citing: Path, ref: str) -> bool:
    """Whether a cited path names a file or directory of the repository: against the root, the
    citing file's directory, ``fmu_src/`` for the package (``sasa/...``) or ``scenarios/`` (tests
    name scenarios as ``interop/x.toml``). A glob must match one (``*_markers``: with a suffix)."""
    bases = [root, citing.parent, root / "fmu_src", root / "scenarios"]
    if "*" in ref:
        return any(any(b.glob(ref)) or any(b.glob(ref + ".*")) for b in bases if b.is_dir())
    return any((b / ref).exists() for b in bases)


def path_problems(root: Path) -> list[str]:
    """'file:line: problem' for every cited repository path that does not exist, and every
    reference to a file outside the repository, in the code, docs and README under root."""
    problems = []
    for f in repo_files(root):
        rel = f.relative_to(root)
        if f.resolve() == Path(__file__).resolve() or rel.parts[0] not in PATH_SCOPES:
            continue            # this file quotes bad references on purpose
        try:
            text = f.read_text()
        except (UnicodeDecodeError, OSError):
            continue
        for lineno, line in enumerate(text.splitlines(), 1):
            for m in OUTSIDE.finditer(line):
                problems.append(f"{rel}:{lineno}: {m.group(0)} is outside the repository")
            for m in PATH.finditer(line):
                ref = m.group(1).rstrip(".,:;")
                if PLACEHOLDER.search(ref) or ref.count("/") == 0:
                    continue
                if not _exists(root, f, ref):
                    problems.append(f"{rel}:{lineno}: {ref} is not in the repository")
    return problems


def test_every_repository_path_cited_exists():
    problems = path_problems(ROOT)
    assert not problems, "\n".join(problems)


BAD_PATHS = [
    ('"""Measured by benchmarks/bench_gone.py."""', "benchmarks/bench_gone.py is not in the repository"),
    ("# the cases of scenarios/paper/slewing_cfg9.toml", "scenarios/paper/slewing_cfg9.toml is not"),
    ("x = 1  # tests/test_nothing.py checks it", "tests/test_nothing.py is not"),
    ('"""See studies/gone/study.py."""', "studies/gone/study.py is not"),
    ("# compiled from sasa/gone_kernel.c", "sasa/gone_kernel.c is not"),
    ('FILES = "scenarios/nowhere/*.toml"', "scenarios/nowhere/*.toml is not"),
    ("# notes: ../shared/MODEL.md", "../shared is outside the repository"),
    ("# see FMI-NOTES, section 3", "FMI-NOTES is outside the repository"),
    ("# ARCHITECTURE.md says so", "ARCHITECTURE.md is outside the repository"),
]


def _tree(tmp_path: Path) -> Path:
    for name in ("scenarios/paper/slewing_cfg1.toml", "tests/test_fmus.py", "benchmarks/bench_a.py",
                 "studies/converged/study.py", "fmu_src/sasa/stepper.py", "docs/model.md"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("# m\n")
    return tmp_path


@pytest.mark.parametrize("where", ["fmu_src/sasa/mod.py", "tests/test_y.py", "benchmarks/b.py",
                                   "scenarios/paper/generate.py", "studies/converged/r.py"])
@pytest.mark.parametrize("text, expect", BAD_PATHS)
def test_a_cited_path_that_is_not_in_the_repository_is_found(tmp_path, where, text, expect):
    root = _tree(tmp_path)
    (root / where).parent.mkdir(parents=True, exist_ok=True)
    (root / where).write_text(text + "\n")
    problems = path_problems(root)
    assert any(expect in p and p.startswith(where) for p in problems), problems


def test_existing_paths_patterns_and_written_names_pass(tmp_path):
    root = _tree(tmp_path)
    (root / "fmu_src" / "sasa" / "mod.py").write_text(
        '"""Runs scenarios/paper/slewing_cfg1.toml (scenarios/paper/*.toml, scenarios/paper/),\n'
        "checked by tests/test_fmus.py and benchmarks/bench_a.py, studied in studies/converged/study.py;\n"
        "the stepper is sasa/stepper.py. Writes results/x/summary.json, build/native/SasaPlant.fmu,\n"
        'scenarios/<set>/, DIR/report.md, OUT/stability.md, tests/... and f"{out}/docs/x.md".\n"""\n')
    assert path_problems(root) == []


# -- the README: a user's guide --------------------------------------------------------------------

README_MAX_LINES = 200
MAKE_CALL = re.compile(r"(?<![\w$(-])make\s+((?:-\S+\s+|[A-Z_]+=\S*\s+)*)([a-z][\w-]*)")


def makefile_targets(makefile: Path) -> set[str]:
    """The targets a Makefile defines (``name:`` at the start of a line, not ``name :=``)."""
    text = makefile.read_text()
    return {t for m in re.finditer(r"^([\w.-]+(?:[ \t]+[\w.-]+)*)[ \t]*:(?!=)", text, re.M)
            for t in m.group(1).split()}


def code_spans(markdown: str) -> list[str]:
    """The inline code spans and the indented or fenced code lines of a markdown text."""
    spans = re.findall(r"`([^`\n]+)`", markdown)
    spans += [line for line in markdown.splitlines() if line.startswith("    ")]
    spans += re.findall(r"^```[^\n]*\n(.*?)^```", markdown, re.M | re.S)
    return spans


def missing_make_targets(root: Path) -> list[str]:
    """'doc: make X' for every ``make X`` in the code of the README and the docs pages whose
    target X is not in the Makefile."""
    targets = makefile_targets(root / "Makefile")
    docs = [root / "README.md", *sorted((root / "docs").rglob("*.md"))]
    return [f"{d.relative_to(root)}: make {m.group(2)}" for d in docs if d.is_file()
            for span in code_spans(d.read_text()) for m in MAKE_CALL.finditer(span)
            if m.group(2) not in targets]


def test_the_readme_is_a_short_guide():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= README_MAX_LINES, f"README.md has {len(lines)} lines (at most {README_MAX_LINES})"


def test_the_readme_names_the_two_commands_and_ci_runs_the_test_one():
    readme = (ROOT / "README.md").read_text()
    assert "    make all\n" in readme and "    make test\n" in readme
    assert re.search(r"^make test$", (ROOT / ".ci" / "run").read_text(), re.M)


def test_every_make_target_the_docs_name_exists():
    named = {m.group(2) for span in code_spans((ROOT / "README.md").read_text())
             for m in MAKE_CALL.finditer(span)}
    assert {"all", "test", "setup", "build"} <= named, named
    problems = missing_make_targets(ROOT)
    assert not problems, "\n".join(problems)


def test_a_make_target_that_is_not_in_the_makefile_is_found(tmp_path):
    (tmp_path / "Makefile").write_text(".PHONY: all test\nVAR := 1\nall: build\n\techo\nbuild setup:\n\ttrue\n"
                                       "test: setup\n\ttrue\n")
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "x.md").write_text("Run `make JOBS=4 all`, then `make -k nowhere`.\n")
    (tmp_path / "README.md").write_text("# r\n\n    make all\n    make test\n    make VAR\n\n"
                                        "Makes the copies; `make setup` and `make bench`.\n")
    assert sorted(missing_make_targets(tmp_path)) == ["README.md: make bench", "docs/x.md: make nowhere"]


# -- the rule on value references is stated once -----------------------------------------------------

RULE = re.compile(r"value\s+references\s+are\s+append-only", re.I)


def rule_statements(root: Path) -> list[str]:
    """The files (relative to root) that state the rule on value references."""
    return sorted(str(f.relative_to(root)) for f in repo_files(root)
                  if f.resolve() != Path(__file__).resolve()
                  and RULE.search(f.read_text(errors="ignore")))


def test_the_value_reference_rule_is_stated_once_in_the_registry():
    assert rule_statements(ROOT) == ["fmu_src/sasa/fmi/registry.py"]


def test_a_second_statement_of_the_rule_is_found(tmp_path):
    (tmp_path / "a.py").write_text('"""**Value references are append-only.**"""\n')
    (tmp_path / "b.md").write_text("As said, value references are\nappend-only.\n")
    assert rule_statements(tmp_path) == ["a.py", "b.md"]

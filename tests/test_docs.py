"""The repository's documents: references resolve, snippets run, nothing points outside the repo.

- Every ``docs/<file>.md §n`` in the code, the tests, the scripts and the documents names a
  numbered heading of that file (``## n.`` or ``### n.m``), and the bare ``§n`` inside a document
  of ``docs/`` names one of its own (``paper §n`` is the paper's).
- Every path ``docs/…`` mentioned exists.
- No text refers to documents that are not in the repository (the internal design notes the
  project was started from).
- Every fenced ``python`` block of the README and of ``docs/`` runs: the blocks of one file in
  order, in one namespace, as a reader would type them into one session. A block preceded by a
  line ``<!-- not run: <reason> -->`` is skipped; the reason is required.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"

#: where references may live: everything a reader of the repository reads
_GLOBS = (
    "wbc/**/*.py",
    "tests/**/*.py",
    "benchmarks/**/*.py",
    "examples/**/*.py",
    "examples/**/*.md",
    "robots/**/*.py",
    "robots/**/*.md",
    "robots/**/*.yaml",
    "tasks/**/*.yaml",
    "docs/**/*.md",
    "README.md",
    "Makefile",
    "pyproject.toml",
)

SECTION_REF = re.compile(r"docs/([\w-]+\.md) §(\d+(?:\.\d+)*)")
LOCAL_REF = re.compile(r"(?<!paper )(?<!\.md )§(\d+(?:\.\d+)*)")
HEADING = re.compile(r"^(#{2,4}) (\d+(?:\.\d+)*)\.? ", re.M)
DOC_PATH = re.compile(r"\bdocs/[\w./-]+\.(?:md|png|html)\b")

#: references to documents outside the repository, and how they were spelled
FOREIGN = re.compile(
    r"\bDESIGN(?:\.md)?[ :]*§|\bDESIGN\.md\b|\bDESIGN:|\bPERF(?:\.md)?\b|\baob\.md\b"
    r"|\bpuma560\.md\b|\bshared/|\bplant brief\b|\bthe brief\b"
)

NOT_RUN = re.compile(r"^<!-- not run: (.+?) -->$")
FENCE = re.compile(r"^```python\n(.*?)^```$", re.M | re.S)


def _files() -> list[Path]:
    seen: set[Path] = set()
    for pattern in _GLOBS:
        for path in ROOT.glob(pattern):
            if ".venv" in path.parts or not path.is_file():
                continue
            seen.add(path)
    return sorted(seen)


def _lines(path: Path) -> list[tuple[int, str]]:
    return list(enumerate(path.read_text(encoding="utf-8").splitlines(), start=1))


def _sections(doc: Path) -> list[str]:
    return [m.group(2) for m in HEADING.finditer(doc.read_text(encoding="utf-8"))]


def _rel(path: Path) -> str:
    return str(path.relative_to(ROOT))


def test_the_documents_exist_and_are_numbered():
    for name in ("design.md", "performance.md"):
        numbers = _sections(DOCS / name)
        assert numbers, f"docs/{name} has no numbered sections"
        assert len(numbers) == len(set(numbers)), f"docs/{name}: a section number repeats"
        # top-level sections 1, 2, 3 …; subsections n.1, n.2 … in order under their section
        top = [n for n in numbers if "." not in n]
        assert top == [str(i) for i in range(1, len(top) + 1)], f"docs/{name}: {top}"
        for t in top:
            subs = [n for n in numbers if n.startswith(t + ".") and n.count(".") == 1]
            assert subs == [f"{t}.{i}" for i in range(1, len(subs) + 1)], f"docs/{name}: {subs}"


def test_every_section_reference_resolves():
    cache: dict[str, set[str]] = {}
    bad = []
    n_refs = 0
    for path in _files():
        for lineno, line in _lines(path):
            for m in SECTION_REF.finditer(line):
                n_refs += 1
                doc, number = m.groups()
                if doc not in cache:
                    target = DOCS / doc
                    cache[doc] = set(_sections(target)) if target.is_file() else set()
                if number not in cache[doc]:
                    bad.append(f"{_rel(path)}:{lineno}: {m.group(0)}")
    assert not bad, "references to sections that do not exist:\n" + "\n".join(bad)
    assert n_refs > 50  # the code does cite the documents (the regex finds them)


def test_references_inside_a_document_resolve():
    bad = []
    for doc in sorted(DOCS.glob("*.md")):
        own = set(_sections(doc))
        for lineno, line in _lines(doc):
            if HEADING.match(line + " "):
                continue
            for m in LOCAL_REF.finditer(line):
                if own and m.group(1) not in own:
                    bad.append(f"{_rel(doc)}:{lineno}: §{m.group(1)}")
    assert not bad, "section references without a heading:\n" + "\n".join(bad)


def test_every_docs_path_exists():
    bad = []
    for path in _files():
        for lineno, line in _lines(path):
            for m in DOC_PATH.finditer(line):
                if not (ROOT / m.group(0)).is_file():
                    bad.append(f"{_rel(path)}:{lineno}: {m.group(0)}")
    assert not bad, "paths under docs/ that do not exist:\n" + "\n".join(bad)


def test_no_reference_to_documents_outside_the_repository():
    me = Path(__file__).resolve()
    bad = [
        f"{_rel(path)}:{lineno}: {line.strip()}"
        for path in _files()
        if path.resolve() != me
        for lineno, line in _lines(path)
        if FOREIGN.search(line)
    ]
    assert not bad, "references to documents that are not in the repository:\n" + "\n".join(bad)


def test_the_foreign_reference_pattern_catches_what_it_should():
    """The check above would fail on each way the missing documents were cited."""
    cited = ["DESIGN §5", "(DESIGN: one-way)", "PERF lesson 2", "see PERF.md", "aob.md §2.4"]
    cited += ["shared/data/puma560.md", "the plant brief"]
    for text in cited:
        assert FOREIGN.search(text), text
    for text in ("DESIGN_RANGES", "FORCE_DESIGNS", "docs/design.md §5", "docs/performance.md §3"):
        assert not FOREIGN.search(text), text


# ------------------------------------------------------------------ snippets


def _snippets(path: Path) -> list[tuple[int, str, str | None]]:
    """(line, code, reason it is not run or None) of each ```python block of ``path``."""
    text = path.read_text(encoding="utf-8")
    out = []
    for m in FENCE.finditer(text):
        lineno = text.count("\n", 0, m.start()) + 2  # the first line of code
        before = text[: m.start()].rstrip("\n").rsplit("\n", 1)[-1]
        marker = NOT_RUN.match(before.strip())
        out.append((lineno, m.group(1), marker.group(1) if marker else None))
    return out


SNIPPET_FILES = [p for p in (ROOT / "README.md", *sorted(DOCS.glob("*.md"))) if _snippets(p)]


def test_snippet_extraction():
    text = "x\n<!-- not run: needs a robot -->\n```python\na = 1\n```\n\n```python\nb = 2\n```\n"
    tmp = DOCS.parent / "tests" / "__snippet_probe__.md"
    try:
        tmp.write_text(text, encoding="utf-8")
        assert _snippets(tmp) == [(4, "a = 1\n", "needs a robot"), (8, "b = 2\n", None)]
    finally:
        tmp.unlink()
    assert _snippets(ROOT / "README.md"), "the README has Python snippets"


@pytest.mark.slow
@pytest.mark.parametrize("path", SNIPPET_FILES, ids=lambda p: _rel(p))
def test_python_snippets_run(path, tmp_path, monkeypatch, capsys):
    snippets = _snippets(path)
    monkeypatch.chdir(tmp_path)  # a snippet that writes files writes them here
    namespace: dict = {"__name__": "__snippet__"}
    for lineno, code, reason in snippets:
        if reason is not None:
            assert reason.strip(), f"{_rel(path)}:{lineno}: say why the snippet is not run"
            continue
        exec(compile(code, f"{_rel(path)}:{lineno}", "exec"), namespace)
    capsys.readouterr()

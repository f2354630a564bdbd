"""Citations in the repository resolve inside it: every ``docs/NAME.md`` a source, test, example or doc
names exists, each ``docs/NAME.md §N.M`` names a numbered heading of that page, each
``docs/verification.md V<n>`` a row of its table, and nothing cites the project's unpublished notes
(``draft-gears.md``, ``longitudinal.md``, a bare ``verification.md`` / ``crash.md``, ``shared/domain/``)
that a user who clones the repository does not have."""
from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SKIP_DIRS = {".git", ".venv", "__pycache__", ".hypothesis", ".pytest_cache", "node_modules", "out", "build",
             "dist", "drawbar.egg-info", ".ci"}
SUFFIXES = {".py", ".toml", ".md"}
THIS = Path(__file__).resolve()

DOC = re.compile(r"(?<![\w/.-])docs/([A-Za-z0-9_-]+\.md)")
OTHER_REPO = re.compile(r"[\w.-]+/[\w.-]+ `$")  # "owner/repo `docs/X.md`": a file of another repository
SECTION = re.compile(r"docs/([A-Za-z0-9_-]+\.md)`?,? ?§ ?(\d+(?:\.\d+)?)")
VCASE = re.compile(r"docs/verification\.md`?,?(?: case)? (V\d+)")
NOTES = re.compile(r"(?<![\w/-])(?:draft-gears|longitudinal)\.md|shared/domain/|(?<![\w/-])(?:verification|crash)\.md")

# Files the lead is rewriting (common rules: not edited by others); their note citations are listed in
# the issue-20 report for the lead to repoint. Nothing else is exempt.
PENDING: set[str] = set()  # files whose citations are still to be repointed


def _sources():
    for p in ROOT.rglob("*"):
        rel = p.relative_to(ROOT)
        if p.suffix in SUFFIXES and p.is_file() and not SKIP_DIRS.intersection(rel.parts[:-1]) and p != THIS:
            yield rel.as_posix(), p.read_text(encoding="utf-8", errors="replace")


def _numbered_headings(page: str) -> set[str]:
    """Numbers of the headings ``## 3. Title`` / ``### 3.2 Title`` of a markdown page."""
    return {m.group(1).rstrip(".") for m in re.finditer(r"^#{2,4} (\d+(?:\.\d+)*)\.? ", page, re.M)}


def test_every_cited_doc_page_exists():
    missing = [(rel, m.group(1)) for rel, text in _sources() for m in DOC.finditer(text)
               if not (ROOT / "docs" / m.group(1)).is_file() and not OTHER_REPO.search(text[:m.start()][-80:])]
    assert not missing, missing


def test_cited_sections_and_verification_cases_exist():
    pages = {p.name: p.read_text(encoding="utf-8") for p in (ROOT / "docs").glob("*.md")}
    cases = set(re.findall(r"^\| (V\d+) \|", pages["verification.md"], re.M))
    assert {f"V{i}" for i in range(1, 10)} <= cases
    bad, n = [], 0
    for rel, text in _sources():
        for name, sec in SECTION.findall(text):
            n += 1
            if name in pages and sec.rstrip(".") not in _numbered_headings(pages[name]):
                bad.append((rel, f"docs/{name} §{sec}"))
        for case in VCASE.findall(text):
            n += 1
            if case not in cases:
                bad.append((rel, f"docs/verification.md {case}"))
    assert n > 50, n  # the patterns still find the citations (they number in the dozens)
    assert not bad, bad


def test_no_citation_of_notes_outside_the_repository():
    found = [(rel, i + 1, line.strip()[:100]) for rel, text in _sources() if rel not in PENDING
             for i, line in enumerate(text.splitlines()) if NOTES.search(line)]
    assert not found, found


def test_the_checks_see_a_broken_citation():
    """The patterns catch what they are for (a check that finds nothing proves nothing)."""
    assert NOTES.search("(draft-gears.md §3)") and NOTES.search("see crash.md") and not NOTES.search("docs/crash.md")
    assert SECTION.findall("(docs/physics.md §9.9)") == [("physics.md", "9.9")]
    assert DOC.findall("see docs/nowhere.md") == ["nowhere.md"] and not (ROOT / "docs" / "nowhere.md").exists()
    physics = (ROOT / "docs" / "physics.md").read_text(encoding="utf-8")
    assert "9.9" not in _numbered_headings(physics) and {"1", "3.2", "6"} <= _numbered_headings(physics)

"""The README stays a product page, the history lives in CHANGELOG.md, and the docs describe the product
in the present tense (no word on how the work was done)."""

import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROCESS_WORDS = re.compile(r"throwaway|(this|last|that|next) session", re.IGNORECASE)


def test_the_readme_is_at_most_1200_words():
    words = len((ROOT / "README.md").read_text().split())  # what `wc -w` counts
    assert words <= 1200, f"README.md is {words} words; history belongs in CHANGELOG.md"


def test_the_changelog_has_the_current_version_first():
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    headings = re.findall(r"^## (\S+)", (ROOT / "CHANGELOG.md").read_text(), flags=re.MULTILINE)
    assert headings[0] == version and "0.1.0" in headings, headings


def test_no_doc_speaks_of_how_the_work_was_done():
    assert PROCESS_WORDS.search("a throwaway probe") and not PROCESS_WORDS.search("once per Blender session")
    pages = [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").rglob("*.md"))]
    found = [f"{p.relative_to(ROOT)}:{i}" for p in pages
             for i, line in enumerate(p.read_text().splitlines(), 1)
             if PROCESS_WORDS.search(line)]  # fmt: skip
    assert found == []


def test_every_result_file_in_docs_is_cited():
    cited = "".join(p.read_text() for p in [ROOT / "README.md", ROOT / "CHANGELOG.md",
                                             *(ROOT / "docs").glob("*.md")])  # fmt: skip
    results = sorted((ROOT / "docs" / "results").iterdir())
    assert results and [p.name for p in results if p.name not in cited] == []

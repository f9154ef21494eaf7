"""References to the design notes point at sections of ``docs/design.md`` that exist.

Code, docstrings, tests, benchmarks and the README cite the design as ``docs/design.md §N``
(older text: ``DESIGN §N``, the same file); the design and the paper are not meant to be
looked for elsewhere in the repository.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DESIGN = ROOT / "docs" / "design.md"
# "docs/design.md §2 and §10", "DESIGN §6, §8": the first § after the name, then any
# further "§N" joined by "and" or commas
REFERENCE = re.compile(r"(?:docs/design\.md|DESIGN)\s+§(\d+)((?:\s*(?:,|and)\s*§\d+)*)")


def sources() -> list[Path]:
    folders = ["sirius_cli", "drivers", "tests", "benchmarks", "docs", "sample_logs"]
    found = [ROOT / "README.md"]
    for folder in folders:
        found += [p for p in (ROOT / folder).rglob("*") if p.suffix in {".py", ".md", ".toml"}]
    return sorted(found)


def sections() -> set[int]:
    return {int(m) for m in re.findall(r"^## (\d+)\. ", DESIGN.read_text(encoding="utf-8"),
                                        flags=re.MULTILINE)}


def references(text: str) -> list[int]:
    out = []
    for match in REFERENCE.finditer(text):
        out.append(int(match.group(1)))
        out += [int(n) for n in re.findall(r"§(\d+)", match.group(2))]
    return out


def test_references_are_parsed_with_their_lists() -> None:
    assert references("(DESIGN §2 and §10) and docs/design.md §6, §8; paper §4") == [2, 10, 6, 8]


def test_the_design_has_its_sections_in_order() -> None:
    assert sorted(sections()) == list(range(1, max(sections()) + 1))


def test_every_design_reference_names_an_existing_section() -> None:
    known = sections()
    dangling = [f"{path.relative_to(ROOT)}: §{n}" for path in sources()
                for n in references(path.read_text(encoding="utf-8")) if n not in known]
    assert dangling == []
    assert sum(len(references(p.read_text(encoding="utf-8"))) for p in sources()) > 20


def test_nothing_points_at_files_the_repository_does_not_have() -> None:
    stale = [str(path.relative_to(ROOT)) for path in sources()
             if path != Path(__file__)
             and re.search(r"\b(?:DESIGN|paper)\.md\b", path.read_text(encoding="utf-8"))]
    assert stale == []

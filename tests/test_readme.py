"""README.md and docs/: the README stays short (<= 120 lines, the two fresh-machine commands in its first
10 lines, no table cell over 150 characters), and every relative link of README.md and docs/**/*.md
names a file that exists (and, with '#anchor', a heading of that file, slugged as GitHub does)."""

from __future__ import annotations

import pathlib
import re

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").rglob("*.md"))
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def _prose(text: str) -> str:
    """``text`` without fenced code blocks and inline code spans (their brackets are not links)."""
    text = re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)
    return re.sub(r"`[^`\n]*`", "", text)


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens.

    >>> slug("Variable projection: f_θ trained (S, C, L; `esl_vp`)")
    'variable-projection-f_θ-trained-s-c-l-esl_vp'
    """
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def anchors(path: pathlib.Path) -> set[str]:
    text = re.sub(r"^```.*?^```", "", path.read_text(), flags=re.S | re.M)
    seen: dict[str, int] = {}
    out = set()
    for h in re.findall(r"^#{1,6} +(.+?) *#*$", text, flags=re.M):
        s = slug(h)
        n = seen.get(s, 0)
        seen[s] = n + 1
        out.add(s if n == 0 else f"{s}-{n}")
    return out


def broken_links(path: pathlib.Path) -> list[str]:
    bad = []
    for target in LINK.findall(_prose(path.read_text())):
        if re.match(r"[a-z]+:", target):  # http:, https:, mailto:
            continue
        file, _, anchor = target.partition("#")
        dest = (path.parent / file).resolve() if file else path
        if not dest.exists():
            bad.append(f"{target} (no file {dest.relative_to(ROOT) if dest.is_relative_to(ROOT) else dest})")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            bad.append(f"{target} (no heading #{anchor})")
    return bad


def test_slug_and_link_check_catch_what_they_should(tmp_path):
    (tmp_path / "a.md").write_text("# Title\n\n## Result: S, C, L (3 seeds)\n\n## Result: S, C, L (3 seeds)\n")
    doc = tmp_path / "b.md"
    doc.write_text("[ok](a.md#result-s-c-l-3-seeds) [dup](a.md#result-s-c-l-3-seeds-1) [web](https://x.org/y)\n"
                   "[gone](missing.md) [bad anchor](a.md#nope) `[code](not-a-link.md)`\n"
                   "```\n[fenced](also-not.md)\n```\n")
    assert [b.split(" ")[0] for b in broken_links(doc)] == ["missing.md", "a.md#nope"]


def test_readme_is_short_and_starts_with_the_two_commands():
    lines = README.read_text().splitlines()
    assert len(lines) <= 120, f"README.md has {len(lines)} lines"
    head = "\n".join(lines[:10])
    assert "bash scripts/demo.sh" in head and "bash scripts/test.sh" in head


def test_readme_table_cells_are_short():
    long = []
    for line in README.read_text().splitlines():
        if line.startswith("|"):
            long += [c.strip() for c in re.split(r"(?<!\\)\|", line.strip().strip("|")) if len(c.strip()) > 150]
    assert not long, long


@pytest.mark.parametrize("path", [README] + DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_point_to_existing_files(path):
    assert not broken_links(path), broken_links(path)

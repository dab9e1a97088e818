"""The README's contents list and in-page links point at headings that exist."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def _headings(text: str) -> list[tuple[int, str]]:
    """(level, title) of every Markdown heading outside fenced code blocks."""
    out, fenced = [], False
    for line in text.splitlines():
        if line.startswith("```"):
            fenced = not fenced
        m = None if fenced else re.match(r"^(#{1,6}) (.+)$", line)
        if m:
            out.append((len(m.group(1)), m.group(2).strip()))
    return out


def _anchor(title: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", title.lower()).replace(" ", "-")


def test_in_page_links_resolve_and_contents_lists_every_section():
    text = README.read_text()
    headings = _headings(text)
    anchors = {_anchor(t) for _, t in headings}
    links = re.findall(r"\]\(#([^)]+)\)", text)
    assert links, "the README has no contents list"
    assert sorted(set(links) - anchors) == []
    sections = [_anchor(t) for level, t in headings if level in (2, 3)]
    assert [a for a in sections if a not in links] == []


def test_anchor_rule_matches_github():
    assert _anchor("Changes to the issues' contracts") == "changes-to-the-issues-contracts"
    assert _anchor("Online detection of a context switch (`python -m auvjax.monitor`)") == (
        "online-detection-of-a-context-switch-python--m-auvjaxmonitor"
    )

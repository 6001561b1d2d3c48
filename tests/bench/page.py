"""Reading the generated performance page back: its sections and their tables."""

import re
from pathlib import Path

PAGE = Path(__file__).resolve().parents[2] / "docs" / "performance.md"


def sections(text):
    """``{heading: body}`` for every ``## `` section of the page."""
    parts = re.split(r"^## (.+)$", text, flags=re.M)
    return dict(zip(parts[1::2], parts[2::2]))


def table_rows(body):
    """The cells of every table row in ``body`` below a header row, tables one after another."""
    rows, lines = [], body.splitlines()
    for above, line in zip(lines, lines[1:]):
        if line.startswith("|") and not re.fullmatch(r"\|(-+\|)+", line) \
                and above.startswith("|"):
            rows.append([cell.strip() for cell in line.strip().strip("|").split("|")])
    return rows


def number(text):
    """The first number in ``text``, thousands separators dropped."""
    return float(re.search(r"-?\d[\d,]*(?:\.\d+)?", text).group(0).replace(",", ""))

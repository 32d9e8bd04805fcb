"""The docs' code runs: every ```python block of a page, in order, in one namespace."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[2] / "docs"
_BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def python_blocks(page: Path) -> list[str]:
    """The page's ```python blocks, in order."""
    return _BLOCK.findall(page.read_text())


@pytest.mark.parametrize("page", ["writing_primitives.md"])
def test_every_python_block_of_the_page_runs(page):
    blocks = python_blocks(DOCS / page)
    assert len(blocks) >= 4, f"{page}: expected its walk-through, found {len(blocks)} blocks"
    namespace: dict[str, object] = {"__name__": f"docs_{page.removesuffix('.md')}"}
    for number, block in enumerate(blocks, 1):
        code = compile(block, f"{page} block {number}", "exec")
        exec(code, namespace)  # noqa: S102 - the docs' own code

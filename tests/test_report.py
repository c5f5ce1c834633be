"""The README's generated tables match the records in assets/ (no number typed by hand)."""

from __future__ import annotations

import json

import pytest

from dacairl import report


def test_readme_is_current_with_assets():
    assert report.update_readme(check=True), "README.md is stale: run `python -m dacairl report`"


def test_render_fills_sections_from_cards(tmp_path):
    text = "x\n<!-- experts:start -->\nold\n<!-- experts:end -->\n<!-- speed:start -->\n<!-- speed:end -->\n"
    out = report.render(text)
    card = json.loads((report.ASSETS / "experts" / "InvertedPendulum-v5.json").read_text())
    assert f"{card['evaluation']['return_mean']:.1f}" in out
    assert "old" not in out


def test_render_requires_markers():
    with pytest.raises(ValueError, match="markers"):
        report.render("no markers here")

"""The README's settings table is the one generated from shared/settings.py."""

from __future__ import annotations

import pytest

from reoi.settings_table import README, REGENERATE, readme_table, settings_markdown, with_table
from shared.settings import Settings


def test_every_setting_has_a_description():
    missing = [name for name, field in Settings.model_fields.items() if not (field.description or "").strip()]
    assert not missing, f"Settings fields without description=: {missing}"


def test_readme_table_matches_settings():
    assert readme_table(README.read_text(encoding="utf-8")) == settings_markdown(), (
        f"README.md's settings table differs from shared/settings.py: run `{REGENERATE}` and commit README.md")


def test_table_lists_every_field_once():
    table = settings_markdown()
    for name in Settings.model_fields:
        assert table.count(f"| `REOI_{name.upper()}` |") == 1
    assert "`REOI_TORCH_DEVICE` | `cpu`" in table and "`REOI_RECORD_DIR` | `out/decisions`" in table


def test_with_table_replaces_only_the_block():
    text = "intro\n<!-- settings-table:start -->\nold\n<!-- settings-table:end -->\nrest\n"
    assert with_table(text, "| new |") == "intro\n<!-- settings-table:start -->\n| new |\n<!-- settings-table:end -->\nrest\n"
    with pytest.raises(ValueError):
        readme_table("no markers")

"""Jaccard scoring on hand-made sets and the thesis tables carried as package data."""

from __future__ import annotations

from pathlib import Path

import pytest

from rig.analysis.thesis_tables import (
    TABLES_FILE,
    THESIS_TABLES,
    jaccard,
    load_tables,
    score_map,
)
from rig.config.loading import ConfigError

HEADER = 'name = "9.1"\nsubtended_angle_deg = 30\nvoltages_v = [14, 18]\n[table.rows]\n'


def test_jaccard_on_hand_made_sets() -> None:
    assert jaccard({"OI"}, {"OI"}) == 1.0
    assert jaccard({"OII", "TC"}, {"OII"}) == 0.5
    assert jaccard({"RI"}, {"OII", "TC"}) == 0.0
    assert jaccard({"OII", "RI", "TC"}, {"OII", "TC", "OI"}) == pytest.approx(2 / 4)
    assert jaccard(set(), {"OI"}) == 0.0
    assert jaccard(set(), set()) == 1.0


def test_tables_as_in_the_thesis() -> None:
    assert sorted(THESIS_TABLES) == [25.0, 45.0, 90.0]
    assert [THESIS_TABLES[a].table for a in (25.0, 45.0, 90.0)] == ["6.1", "6.2", "6.3"]
    assert THESIS_TABLES[25.0].cells[(3.5, 14.0)] == {"OII", "RI", "TC"}
    assert THESIS_TABLES[25.0].cells[(6.0, 18.0)] == {"RI", "TC"}  # "RI (6.2) / TC"
    assert (1.5, 18.0) not in THESIS_TABLES[25.0].cells  # blank in table 6.1


def test_tables_hold_every_filled_cell_of_the_thesis() -> None:
    """Counted off the thesis: 34, 32 and 32 filled cells of the 12 × 3 in tables 6.1-6.3,
    and cells read off each table's corners and its one annotated cell."""
    assert [len(THESIS_TABLES[a].cells) for a in (25.0, 45.0, 90.0)] == [34, 32, 32]
    assert THESIS_TABLES[45.0].cells[(1.5, 22.0)] == {"OI"}
    assert (1.5, 14.0) not in THESIS_TABLES[45.0].cells
    assert THESIS_TABLES[90.0].cells[(2.5, 14.0)] == {"OI", "RI"}
    assert THESIS_TABLES[90.0].cells[(6.0, 22.0)] == {"RI", "TC"}
    assert THESIS_TABLES[90.0].cells[(7.0, 22.0)] == {"TC"}


def test_the_tables_are_package_data_beside_the_module() -> None:
    """Read through importlib.resources from the installed package, not from any folder
    outside it (pyproject's package-data carries the file into a wheel)."""
    assert TABLES_FILE.name == "thesis_tables.toml"
    assert Path(str(TABLES_FILE)).parent == Path(load_tables.__code__.co_filename).parent


@pytest.mark.parametrize(("body", "message"), [
    (HEADER + '"2" = ["OI", "OI", "OI"]\n', "row 2 Hz has 3 cells for 2 voltages"),
    (HEADER + '"2" = ["OI", "RII"]\n', "table.0.rows.2.1"),
    ('colour = "red"\n' + HEADER + '"2" = ["OI", "OI"]\n', "table.0.colour: unknown key"),
])
def test_a_malformed_table_is_refused_naming_the_field(tmp_path, body: str, message: str) -> None:
    path = tmp_path / "tables.toml"
    path.write_text("[[table]]\n" + body, encoding="utf-8")
    with pytest.raises(ConfigError, match=message) as caught:
        load_tables(path)
    assert str(path) in str(caught.value)


def test_score_map_averages_over_thesis_cells_only(tmp_path) -> None:
    path = tmp_path / "tables.toml"
    path.write_text(
        "[[table]]\nname = \"9.1\"\nsubtended_angle_deg = 30\nvoltages_v = [14]\n"
        '[table.rows]\n"2" = ["OI"]\n"3" = ["OII/TC"]\n"4" = ["RI"]\n"5" = [""]\n',
        encoding="utf-8",
    )
    table = load_tables(path)
    found = {
        (30.0, 2.0, 14.0): {"OI"},  # 1
        (30.0, 3.0, 14.0): {"OII"},  # 1/2
        (30.0, 5.0, 14.0): {"TC"},  # not in the table: ignored
    }
    (score,) = score_map(found, table)
    assert score.table == "9.1"
    assert score.score == pytest.approx(0.75)
    assert score.missing == [(4.0, 14.0)]

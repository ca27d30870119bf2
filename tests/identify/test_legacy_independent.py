"""`rig import legacy` on captures of the independent rig (`tests/independent_rig`), which
shares no code with the model or the import: the board's kind is told from the capture."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from rig.cli import app
from rig.recording import read_session
from tests.independent_rig import EVERY_MS, UNO, free_decay

RIG = Path(__file__).resolve().parents[2] / "configs" / "rig-45deg.toml"


@pytest.mark.parametrize(("seed", "board"), [(21, UNO), (22, EVERY_MS)])
def test_the_board_kind_is_told_from_the_capture(tmp_path: Path, seed: int, board: str) -> None:
    capture = free_decay(seed, tmp_path, duration_s=8.0, board=board)
    out = tmp_path / "s.mcap"
    result = CliRunner().invoke(app, ["import", "legacy", "--arduino", str(capture.arduino),
                                      "--rig", str(RIG), "-o", str(out)])
    assert result.exit_code == 0, result.output
    data = read_session(out)
    note = data.metadata["import_arduino_board"]
    assert ("counts every millisecond" in note) == (capture.setup.board == EVERY_MS), note
    dropped = json.loads(data.metadata["import_arduino_lines_dropped"])
    # The noise burst takes a few lines; nothing else may go.
    assert dropped < 0.01 * len(data.angle.time), (dropped, note)

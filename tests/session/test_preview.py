"""The waveform preview (rig.waveforms.plots) that `rig upload --preview` and `rig waveform
--preview` both draw."""

from __future__ import annotations

from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from rig.waveforms import square
from rig.waveforms.plots import PREVIEW_MIN_SECONDS, draw_preview, preview_span_s


def test_the_preview_shows_whole_periods_covering_two_seconds() -> None:
    fast = square(4.0, points_per_period=6)
    assert preview_span_s(fast) == pytest.approx(2.0)  # 8 periods of 0.25 s
    slow = square(0.3, points_per_period=6)
    assert preview_span_s(slow) == pytest.approx(slow.period)  # one period, longer than 2 s
    assert slow.period > PREVIEW_MIN_SECONDS


def test_draws_a_png(tmp_path: Path) -> None:
    path = tmp_path / "preview.png"
    draw_preview(square(4.0, points_per_period=6), path)
    picture = matplotlib.image.imread(path)
    assert picture.shape[0] > 200 and picture.shape[1] > 800
    assert np.ptp(picture[..., :3]) > 0.5  # something is drawn on it


def test_a_span_of_no_time_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="more than 0 s"):
        draw_preview(square(4.0), tmp_path / "p.png", seconds=0.0)
    assert not (tmp_path / "p.png").exists()

"""The tactile image's frequency axis as the analyses use it: checked against images rendered by the one
spectrogram definition, not against a copy of the formula."""

from __future__ import annotations

import numpy as np
import pytest

from spectrobot_lerobot.analysis import bands as axes
from spectrobot_lerobot.dsp.render import render_spectrogram
from spectrobot_lerobot.dsp.spectrogram import SpectrogramSettings

FS = 20_000.0


@pytest.mark.parametrize(("n_fft", "height"), [(512, 112), (512, 224), (64, 224), (256, 32)])
def test_a_tone_lights_the_row_the_axis_names(n_fft, height):
    s = SpectrogramSettings(sample_rate=FS, n_fft=n_fft, height=height, width=8, db_min=-120, db_max=0)
    t = np.arange(s.history) / FS
    for f in (1234.0, 3000.0, 6100.0, 8800.0):
        image = render_spectrogram(np.sin(2 * np.pi * f * t), FS, n_fft=n_fft, height=height, width=8,
                                   db_min=-120, db_max=0)
        column = image[:, -1, 0].astype(int)
        bright = np.flatnonzero(column >= column.max() - 1)  # the rows of the tone's bin (several when upsampled)
        row = axes.frequency_to_row(s, f)
        assert bright[0] - 1 <= row <= bright[-1] + 2, (f, bright, row)
        assert axes.row_to_frequency(s, row) == pytest.approx(f)


def test_bands_partition_the_rows_by_centre_frequency():
    s = SpectrogramSettings(sample_rate=FS, n_fft=512, height=112)
    bands = axes.frequency_bands(s, 500.0)
    assert len(bands) == 20
    assert [b.index for b in bands] == list(range(20))
    rows = np.concatenate([np.arange(b.start, b.stop) for b in bands])
    assert sorted(rows) == list(range(112))  # every row in exactly one band
    centres = axes.row_centres_hz(s)
    for b in bands:
        # every band holds exactly the rows whose centre lies in [nominal_lo, nominal_hi): the lowest too
        assert np.all(centres[b.rows] >= b.nominal_lo - 1e-9) and np.all(centres[b.rows] < b.nominal_hi), b
        assert b.nominal_hi - b.nominal_lo == 500.0
        assert b.f_lo < b.f_hi
    assert bands[0].start > bands[-1].start  # the lowest band is at the bottom of the image
    assert axes.row_spacing_hz(s) == pytest.approx(257 * FS / 512 / 112)


def test_a_band_narrower_than_a_row_is_refused():
    s = SpectrogramSettings(sample_rate=FS, n_fft=512, height=112)
    with pytest.raises(ValueError, match=r"band_hz=50 is invalid: it must be at least one image row, 89.63 Hz at "):
        axes.frequency_bands(s, 50)


def test_column_groups_and_times():
    assert axes.column_groups(224, 16) == [slice(c, c + 16) for c in range(0, 224, 16)]
    assert axes.column_groups(10, 4) == [slice(0, 4), slice(4, 8), slice(8, 10)]
    with pytest.raises(ValueError, match="patch_columns=0 is invalid"):
        axes.column_groups(10, 0)
    s = SpectrogramSettings(sample_rate=FS, n_fft=512)
    assert axes.column_edge_s(s, 224) == 0.0  # the newest column ends at the frame
    assert axes.column_edge_s(s, 0) == pytest.approx(-224 * 256 / FS)  # one hop per column

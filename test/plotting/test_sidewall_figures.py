"""The side-wall figure module: data and files (no pixel checks)."""

from __future__ import annotations

import numpy as np
import pytest

from helpers.paths import TABLE1_CONFIG
from tyre_wave_ros.model import load_tyre_yaml
from tyre_wave_ros.model.sidewall import sidewall_stiffness_matrices
from tyre_wave_ros.plotting.sidewall_figures import make_sidewall_figures, sidewall_figure_data


def test_figure_data_are_the_model():
    tyre = load_tyre_yaml(TABLE1_CONFIG)
    f = np.geomspace(10, 1e4, 40)
    data = {d.stem: d for d in sidewall_figure_data(tyre, f)}
    assert len(data) == 12
    fig3 = data['fig03_vertical_stiffness']
    ref = sidewall_stiffness_matrices(tyre.sidewall, f).vertical_transfer
    np.testing.assert_array_equal(fig3.curves[1].values, ref)
    for d in data.values():
        for c in d.curves:
            assert np.all(np.isfinite(c.values)), (d.stem, c.label)


@pytest.mark.long
def test_make_figures_writes_png_and_csv(tmp_path, monkeypatch):
    import tyre_wave_ros.plotting.sidewall_figures as mod

    monkeypatch.setattr(mod, 'FREQUENCY_HZ', np.geomspace(10, 1e4, 30))
    tyre = load_tyre_yaml(TABLE1_CONFIG)
    messages = []
    paths = make_sidewall_figures(tyre, tmp_path, messages.append)
    assert len(paths) == 24 and all(p.stat().st_size > 0 for p in paths)
    assert messages
    header = (tmp_path / 'fig03_vertical_stiffness.csv').read_text().splitlines()[0]
    assert header.startswith('frequency_hz,') and 'transfer modulus abs' in header


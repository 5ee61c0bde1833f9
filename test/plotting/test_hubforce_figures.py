"""The full-tyre figures (Figs. 15-17, 20, 21) are written as PNG + CSV with the plotted numbers."""

from __future__ import annotations

import csv

import numpy as np

from helpers.paths import DEFAULT_CONFIG
from tyre_wave_ros.model import hubforce as hf
from tyre_wave_ros.model import load_tyre_yaml
from tyre_wave_ros.plotting.tyre_figures import make_tyre_figures


def test_make_tyre_figures(tmp_path):
    tyre = load_tyre_yaml(DEFAULT_CONFIG)
    messages = []
    paths = make_tyre_figures(tyre, tmp_path, progress=messages.append)
    names = sorted(p.name for p in paths)
    for stem in ('fig15_radial_line_input_mobility', 'fig16_radial_line_transfer_mobility_180deg',
                 'fig17_tangential_line_input_mobility', 'fig18_radial_point_input_mobility',
                 'fig19_radial_point_transfer_mobility_180deg', 'fig20_hub_force_per_displacement',
                 'fig21_hub_force_components'):
        assert f'{stem}.png' in names and f'{stem}.csv' in names
    assert all(p.stat().st_size > 1000 for p in paths) and messages
    with (tmp_path / 'fig21_hub_force_components.csv').open() as fh:
        rows = list(csv.DictReader(fh))
    f = np.array([float(r['frequency_hz']) for r in rows])
    total = np.array([float(r['total_real']) + 1j * float(r['total_imag']) for r in rows])
    # the CSV holds the model's numbers (8 significant digits written)
    np.testing.assert_allclose(total, hf.hub_force_transfer(tyre, f).total, rtol=1e-6)

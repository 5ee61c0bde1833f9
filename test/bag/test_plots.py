"""The validation plots (bag/plots.py): every PNG drawn without matplotlib's mathtext, decades labelled plainly.

Mathtext (``$10^{2}$``, the default labels of a log axis) builds its parser on first use, a cost every fresh
process that draws (validate's plotting child, each campaign worker) paid for the spectrum plot's labels.
"""

from __future__ import annotations

import numpy as np
import pytest

from tyre_wave_ros.bag.plots import draw_validation, plot_names


def _data() -> dict:
    f = np.linspace(0.0, 2000.0, 257)
    nominal = ['20', '25', '31.5', '40', '50', '63', '80', '100', '125', '160', '200']
    pred = np.linspace(40.0, 80.0, len(nominal))
    return {'measured': True, 'band_label': '',
            'spectrum': {'frequency_hz': f, 'count': 30, 'bins': f.size, 'predicted': 60.0 + np.sin(f / 100.0),
                         'measured': 60.0 + np.cos(f / 100.0), 'change': None},
            'bands': {'nominal': nominal, 'pred': pred, 'meas': pred + 1.0, 'limits': None},
            'messages': {'t': np.linspace(0.0, 3.0, 30), 'level_diff_db': np.linspace(-1.0, 1.0, 30),
                         'band_rms_diff_db': np.linspace(0.0, 1.0, 30)}}


def test_plots_need_no_mathtext_and_label_decades_plainly(tmp_path, monkeypatch):
    from matplotlib import mathtext

    def refuse(*args, **kwargs):
        raise AssertionError(f'mathtext used for {args[1] if len(args) > 1 else args!r}')

    monkeypatch.setattr(mathtext.MathTextParser, 'parse', refuse)
    labels: dict[str, list[str]] = {}

    def save(fig, path):
        fig.savefig(path)                      # draws: a label needing mathtext raises here
        labels[path.name] = [t.get_text() for ax in fig.axes for t in ax.get_xticklabels() if t.get_visible()]
        return path

    data = _data()
    written = draw_validation(data, tmp_path, save=save)
    assert [p.name for p in written] == plot_names(data) == ['spectrum.png', 'third_octave.png',
                                                             'level_difference.png']
    assert all(p.stat().st_size > 0 for p in written)
    decades = [t for t in labels['spectrum.png'] if t]
    assert {'10', '100', '1000'} <= set(decades), decades
    assert not any('$' in t or '^' in t for t in decades), decades


def test_the_refusal_would_catch_a_log_axis_with_default_labels(tmp_path, monkeypatch):
    """The check above can fail: matplotlib's default log-axis labels go through mathtext."""
    from matplotlib import mathtext
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    def refuse(*args, **kwargs):
        raise AssertionError('mathtext used')

    monkeypatch.setattr(mathtext.MathTextParser, 'parse', refuse)
    fig = Figure()
    FigureCanvasAgg(fig)
    fig.subplots().semilogx([1.0, 10.0, 1000.0], [0.0, 1.0, 2.0])
    with pytest.raises(AssertionError, match='mathtext used'):
        fig.savefig(tmp_path / 'default.png')

"""The campaign's box plot draws what ``Axes.boxplot`` draws: the same boxes, medians, whiskers, caps and fliers.

``campaign_bands.png`` draws its box plot from four line collections and one
marker line instead of ``Axes.boxplot``'s seven lines per box; the geometry and
the styles must stay matplotlib's.
"""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib import colors

from tyre_wave_ros.bag.plots import figure
from tyre_wave_ros.campaign.plots import _box_plot

#: Columns with fliers above and below, one point, two equal points, a skewed one and a long one.
COLUMNS = [np.array([0.0, 1.0, 1.2, 1.4, 1.5, 9.0, -7.0]), np.array([2.5]), np.array([-1.0, -1.0]),
           np.array([0.1, 0.2, 0.3, 0.4, 5.0]),
           np.random.default_rng(3).normal(0.0, 1.0, 200)]
POSITIONS = np.array([0.0, 1.0, 3.0, 4.0, 6.0])


def _segments_of_lines(lines):
    return [np.column_stack([line.get_xdata(), line.get_ydata()]).astype(float) for line in lines]


def _drawn():
    """Return (matplotlib's boxplot artists, ours: the collections and the flier line, by role)."""
    _, theirs = figure(4.0, 3.0)
    reference = theirs.boxplot(COLUMNS, positions=POSITIONS, widths=0.6)
    _, ours = figure(4.0, 3.0)
    _box_plot(ours, COLUMNS, POSITIONS, width=0.6)
    return reference, ours


def test_the_box_plot_has_the_geometry_of_matplotlibs():
    reference, ours = _drawn()
    whiskers, caps, boxes, medians = ours.collections
    for role, collection in (('whiskers', whiskers), ('caps', caps), ('boxes', boxes), ('medians', medians)):
        got = [np.asarray(s, dtype=float) for s in collection.get_segments()]
        want = _segments_of_lines(reference[role])
        assert len(got) == len(want), role
        for g, w in zip(got, want, strict=True):
            np.testing.assert_allclose(g, w, rtol=0, atol=1e-12, err_msg=role)
    (flier_line,) = ours.lines
    want = np.concatenate(_segments_of_lines(reference['fliers']))
    got = np.column_stack([flier_line.get_xdata(), flier_line.get_ydata()]).astype(float)
    assert len(got) == len(want)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    assert {(0.0, -7.0), (0.0, 9.0), (4.0, 5.0)} <= {tuple(p) for p in got}    # beyond 1.5 IQR of their boxes


@pytest.mark.parametrize('role', ['whiskers', 'caps', 'boxes', 'medians'])
def test_the_box_plot_has_the_styles_of_matplotlibs(role):
    reference, ours = _drawn()
    collection = ours.collections[['whiskers', 'caps', 'boxes', 'medians'].index(role)]
    line = reference[role][0]
    assert colors.same_color(collection.get_edgecolor()[0], line.get_color())
    assert collection.get_linewidth()[0] == pytest.approx(line.get_linewidth())
    assert collection.get_linestyle()[0] == (0.0, None) and line.get_linestyle() == '-'


def test_the_fliers_have_the_markers_of_matplotlibs():
    reference, ours = _drawn()
    (flier_line,) = ours.lines
    line = reference['fliers'][0]
    assert flier_line.get_marker() == line.get_marker() and flier_line.get_linestyle() == line.get_linestyle()
    assert flier_line.get_markersize() == line.get_markersize()
    assert colors.same_color(flier_line.get_markeredgecolor(), line.get_markeredgecolor())
    assert flier_line.get_markerfacecolor() == line.get_markerfacecolor()


def test_the_axis_limits_hold_every_whisker_and_flier():
    _, ours = _drawn()
    low, high = ours.get_ylim()
    assert low <= -7.0 and high >= 9.0

"""Rules for the package's matplotlib code, checked on its source.

Every legend names its place (``loc=``).  Without it matplotlib searches for the
best place by testing every plotted point, and when that search takes more than a
second (a time series of 10 kHz samples, a loaded machine) it warns "Creating
legend with loc="best" can be slow": a warning that depends on the machine's speed
(under the suite's ``filterwarnings = error`` the command then fails).  An explicit
``loc='best'`` keeps the search without the warning; plots of many points use a
fixed corner.
"""

from __future__ import annotations

import ast

from helpers.paths import REPO


def _legend_calls_without_loc(source: str) -> list[int]:
    return [node.lineno for node in ast.walk(ast.parse(source))
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == 'legend'
            and not any(k.arg == 'loc' for k in node.keywords)]


def test_every_legend_names_its_place():
    missing = [f'{path.relative_to(REPO)}:{line}' for path in sorted((REPO / 'tyre_wave_ros').rglob('*.py'))
               for line in _legend_calls_without_loc(path.read_text(encoding='utf-8'))]
    assert not missing, f'legend() without loc= (matplotlib then warns on a slow machine): {missing}'


def test_the_rule_sees_a_legend_without_loc():
    assert _legend_calls_without_loc('ax.legend(fontsize=8)\nax.legend(loc="best")\n') == [1]

"""Regenerate the parameter table of docs/parameters.md from the schema.

Usage: python tools/gen_parameter_docs.py [--check]

The table sits between the markers ``<!-- parameters:begin -->`` and
``<!-- parameters:end -->``; with --check the script exits 1 if it is stale.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tyre_wave_ros.model.parameters import PARAMETER_SPECS  # noqa: E402

BEGIN, END = '<!-- parameters:begin -->', '<!-- parameters:end -->'


def table() -> str:
    """Return the Markdown table of every parameter."""
    rows = ['| parameter | default | unit | allowed | meaning |', '|---|---|---|---|---|']
    for s in PARAMETER_SPECS:
        default = repr(s.default) if isinstance(s.default, str) else str(s.default).lower()
        rows.append(f'| `{s.name}` | {default} | {s.unit} | {s.range_text()} | {s.description} |')
    return '\n'.join(rows)


def main() -> int:
    """Rewrite (or check) the table."""
    path = ROOT / 'docs' / 'parameters.md'
    text = path.read_text()
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    new = f'{head}{BEGIN}\n{table()}\n{END}{tail}'
    if '--check' in sys.argv:
        if new != text:
            print('docs/parameters.md is stale: run python tools/gen_parameter_docs.py', file=sys.stderr)
            return 1
        return 0
    path.write_text(new)
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""The README's bag walk-through runs exactly as written, against the real node."""

from __future__ import annotations

import json
import os
import re
import shlex

import pytest

from helpers.bag import cli
from helpers.paths import REPO

README = (REPO / 'README.md').read_text()
WALKTHROUGH = re.search(r'\n## Bags: example recording.*?(?=\n## )', README, flags=re.S).group(0)
BLOCKS = [[line for line in block.splitlines() if line and not line.startswith('.')]
          for block in re.findall(r'```sh\n(.*?)```', WALKTHROUGH, flags=re.S)]


@pytest.mark.ros
@pytest.mark.slow
def test_walkthrough_commands_run_as_written(tmp_path, monkeypatch, start_node):
    commands = [shlex.split(line) for block in BLOCKS for line in block]
    assert [c[:2] for c in commands] == [
        ['tyre-wave', 'make-example-bag'], ['tyre-wave', 'validate'], ['tyre_wave_node', '--ros-args'],
        ['tyre-wave', 'replay'], ['tyre-wave', 'validate']]
    os.symlink(REPO / 'config', tmp_path / 'config')
    monkeypatch.chdir(tmp_path)
    proc = None
    try:
        for command in commands:
            if command[0] == 'tyre_wave_node':
                proc = start_node(*command[2:], surrogate=True)   # as written; run in the repository (config/)
                continue
            assert cli(*command[1:]) == 0, command
    finally:
        if proc is not None:
            assert proc.stop() == 0, proc.output()
    plots = re.findall(r'`(out/[^`]+\.png)`', WALKTHROUGH)
    assert plots and all((tmp_path / p).is_file() for p in plots)
    check = json.loads((tmp_path / 'out' / 'replayed_check' / 'report.json').read_text())
    assert check['counts']['compared'] == 300
    assert abs(check['overall']['level_diff_db']) < 1e-9

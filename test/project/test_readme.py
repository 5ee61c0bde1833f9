"""The README stays true: its Python example runs, and each model console example prints what it shows."""

from __future__ import annotations

import re
import shlex

import pytest

from helpers.paths import REPO
from tyre_wave_ros.cli.main import main

README = (REPO / 'README.md').read_text()


def test_readme_python_example_runs(monkeypatch):
    blocks = re.findall(r'```python\n(.*?)```', README, flags=re.S)
    assert blocks, 'README has no python example'
    monkeypatch.chdir(REPO)
    for block in blocks:
        exec(compile(block, 'README.md', 'exec'), {})  # noqa: S102 - our own README


# call-stiffness prints what the running node serves, which is what `stiffness` prints for the same
# arguments (test_node_cli checks the node against the library); here it is checked without a node.
_CONSOLE = [(c.replace('tyre-wave call-stiffness ', 'tyre-wave stiffness '), out) for c, out in re.findall(
    r'```console\n\$ (tyre-wave (?:stiffness|params|call-stiffness) [^\n]+)\n(.*?)```', README, flags=re.S)]


@pytest.mark.parametrize(('command', 'shown'), _CONSOLE, ids=[c[:60] for c, _ in _CONSOLE])
def test_readme_console_examples_are_current(command, shown, capsys, monkeypatch):
    monkeypatch.chdir(REPO)
    assert main(shlex.split(command)[1:]) == 0
    assert capsys.readouterr().out.rstrip() == shown.rstrip(), f'README output of "{command}" is stale'


def test_readme_has_console_examples():
    assert len(_CONSOLE) >= 3

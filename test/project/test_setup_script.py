"""tools/setup_env.sh: missing system prerequisites are named with the command that installs them."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from helpers.paths import REPO


def _fake_path(tmp_path, keep):
    bin_dir = tmp_path / 'bin'
    bin_dir.mkdir()
    for name in keep:
        # The real CPython 3.11 behind this venv (a pyenv shim on PATH would need pyenv's PATH).
        found = str(Path(sys.base_prefix) / 'bin' / 'python3.11') if name == 'python3.11' else shutil.which(name)
        if not Path(found or '/nonexistent').exists():
            found = None
        if found is None:
            pytest.skip(f'{name} is not on this machine')
        os.symlink(found, bin_dir / name)
    return str(bin_dir)


@pytest.mark.parametrize(('missing', 'message'), [
    ('cmake', 'cmake (apt-get install cmake)'),
    ('c++', 'a C++ compiler (apt-get install g++)'),
])
def test_missing_prerequisite_is_named(tmp_path, missing, message):
    tools = {'python3.11', 'dirname', 'cmake', 'c++', 'g++', 'cc', 'gcc'}
    if missing == 'c++':
        tools -= {'c++', 'g++'}
    else:
        tools.discard(missing)
    env = {'PATH': _fake_path(tmp_path, sorted(tools)), 'HOME': str(tmp_path)}
    result = subprocess.run(['/bin/bash', str(REPO / 'tools' / 'setup_env.sh')], env=env, capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 1, result.stdout + result.stderr
    assert 'missing system prerequisites' in result.stderr and message in result.stderr, result.stderr
    assert 'Traceback' not in result.stderr
    assert not (tmp_path / '.venv').exists()

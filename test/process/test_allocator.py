"""keep_freed_memory (allocator.py): glibc keeps the model's freed temporaries, so a repeated call faults no pages.

Each check runs in a fresh interpreter: mallopt changes the whole process, and
the thresholds glibc chose for this test process depend on what ran before.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

from tyre_wave_ros.process import allocator

REPO = Path(__file__).resolve().parents[2]
GLIBC = platform.system() == 'Linux' and platform.libc_ver()[0] == 'glibc'

# Minor page faults per call of the four side-wall stiffnesses at 4096 frequencies (paper Table 1 tyre),
# after one warm-up call.  The arrays of one call are about 7 MB: with glibc's default thresholds the
# heap's top is trimmed after the call and the next call faults in 250-680 pages (measured, bench_allocator).
PROBE = r'''
import json, resource, sys
from tyre_wave_ros.process import allocator
state = allocator.keep_freed_memory() if sys.argv[1] == 'call' else None
import numpy as np
from tyre_wave_ros.model import load_tyre_yaml
from tyre_wave_ros.model.sidewall import sidewall_stiffness_matrices
sw = load_tyre_yaml('config/paper_table1_sidewall.yaml').sidewall
f = np.geomspace(0.1, 1e4, 4096)
sidewall_stiffness_matrices(sw, f)
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(5):
    sidewall_stiffness_matrices(sw, f)
faults = (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 5
print(json.dumps({'state': state, 'again': allocator.keep_freed_memory() if state else None,
                  'describe': allocator.describe(), 'faults': faults}))
'''


def _environment(**env: str) -> dict[str, str]:
    """Return this process's environment without any malloc setting of its own, plus ``env``."""
    drop = {allocator.ENVIRONMENT_VARIABLE, 'GLIBC_TUNABLES', *allocator.GLIBC_ENVIRONMENT}
    return {**{k: v for k, v in os.environ.items() if k not in drop}, **env}


def _probe(mode: str, **env: str) -> dict:
    done = subprocess.run([sys.executable, '-c', PROBE, mode], cwd=REPO, capture_output=True, text=True,
                          env=_environment(**env), timeout=120, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not GLIBC, reason='the thresholds are glibc mallopt settings')
def test_kept_memory_means_no_page_faults_on_a_repeated_call():
    kept = _probe('call')
    assert kept['state'] == 'kept' and kept['again'] == 'kept'
    assert 'freed memory kept' in kept['describe'] and '32 MiB' in kept['describe']
    assert kept['faults'] < 20, kept
    # The control: without the call the same work faults (so the check above can fail, and the setting matters).
    default = _probe('skip')
    assert 'not called' in default['describe']
    assert default['faults'] > 50, default


@pytest.mark.skipif(not GLIBC, reason='the thresholds are glibc mallopt settings')
def test_environment_variable_leaves_malloc_alone():
    out = _probe('call', TYRE_WAVE_KEEP_FREED_MEMORY='0')
    assert out['state'] == 'unchanged: TYRE_WAVE_KEEP_FREED_MEMORY=0'
    assert out['describe'] == 'malloc: unchanged: TYRE_WAVE_KEEP_FREED_MEMORY=0'
    assert out['faults'] > 50, out


@pytest.mark.skipif(not GLIBC, reason='the thresholds are glibc mallopt settings')
@pytest.mark.parametrize(('name', 'value', 'state'), [
    ('MALLOC_TRIM_THRESHOLD_', '65536', 'unchanged: MALLOC_TRIM_THRESHOLD_ is set in the environment'),  # Dask's nanny
    ('GLIBC_TUNABLES', 'glibc.malloc.trim_threshold=65536', 'unchanged: GLIBC_TUNABLES sets malloc'),
])
def test_a_malloc_policy_set_in_the_environment_is_left_alone(name, value, state):
    out = _probe('call', **{name: value})
    assert out['state'] == state
    assert out['faults'] > 50, out


def test_the_cli_keeps_freed_memory():
    code = ('import sys; from tyre_wave_ros.cli import main as cli\n'
            'from tyre_wave_ros.process import allocator\n'
            'rc = cli.main(["stiffness", "--quantity", "sidewall_vertical_input", "--frequencies-hz", "100"])\n'
            'print("STATE", allocator.describe())\n'
            'sys.exit(rc)')
    done = subprocess.run([sys.executable, '-c', code], cwd=REPO, capture_output=True, text=True, timeout=120,
                          env=_environment())
    assert done.returncode == 0, done.stderr
    state = done.stdout.strip().splitlines()[-1]
    assert state == ('STATE malloc: freed memory kept (M_MMAP_THRESHOLD 32 MiB, M_TRIM_THRESHOLD 256 MiB)' if GLIBC
                     else 'STATE malloc: unchanged: the C library is not glibc'), done.stdout

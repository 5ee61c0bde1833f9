"""Every CLI input is read by one set of rules: no FIFO or device (it blocked for ever), each YAML key once.

The tyre node refused a config with a key given twice while ``params``,
``stiffness``, ``fit``, ``validate`` and ``campaign`` took its last value in
silence; a FIFO given as ``--config``, a CSV or ``--psd-csv`` made the command
wait for a writer for ever.  Both are now one line, exit code 2, for every
command that reads such a file.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time

import pytest

from helpers.bag import cli, make_bag, one_line_error
from helpers.outputs import cli_command
from helpers.paths import REPO

DUPLICATE = ('tyre_wave_node:\n  ros__parameters:\n    pressure_pa: 2.0e5\n    sidewall:\n'
             '      shear_modulus_pa: 2.5e6\n    pressure_pa: 2.6e5\n')


def test_a_config_with_a_key_given_twice_is_refused_by_every_reader(tmp_path, capsys):
    config = tmp_path / 'dup.yaml'
    config.write_text(DUPLICATE, encoding='utf-8')
    bag = make_bag(tmp_path / 'bag', 'sqlite3', messages=3, bins=16)
    measured = tmp_path / 'm.csv'
    measured.write_text('frequency_hz,real,imag\n10,1,0\n20,1,0\n30,1,0\n', encoding='utf-8')
    commands = {
        'params': ['params'],
        'stiffness': ['stiffness', '--quantity', 'hub_force_per_displacement', '--frequencies-hz', '10'],
        'fit': ['fit', '--measured', 'hub_force_per_displacement', measured, '--parameter', 'pressure_pa'],
        'validate': ['validate', bag, '--out', tmp_path / 'v'],
        'campaign': ['campaign', bag, '--out', tmp_path / 'c', '--workers', '1'],
        'figures': ['figures', '--out', tmp_path / 'f'],
        'force-psd': ['force-psd', '--road-class', 'B', '--speed-kmh', '50'],
        'make-example-bag': ['make-example-bag', tmp_path / 'e'],
    }
    for name, args in commands.items():
        capsys.readouterr()
        assert cli(*args, '--config', config) == 2, name
        line = one_line_error(capsys.readouterr().err)
        assert f"{config}:6:5: not valid YAML (key 'pressure_pa' is given twice, first on line 3" in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ['bag', 'dup.yaml', 'm.csv']


def _fifo_cases(tmp_path):
    """Return ``{what: argv}``: every way a CLI input file is given, each a FIFO."""
    def fifo(name: str) -> str:
        path = tmp_path / name
        os.mkfifo(path)
        return str(path)

    return {
        'params --config': ['params', '--config', fifo('a.yaml')],
        'make-example-bag --config': ['make-example-bag', str(tmp_path / 'e'), '--config', fifo('b.yaml')],
        'fit --measured': ['fit', '--measured', 'hub_force_per_displacement', fifo('m.csv'), '--parameter',
                           'pressure_pa'],
        'send-spectrum --csv': ['send-spectrum', '--csv', fifo('s.csv'), '--timeout', '1'],
        'force-psd --psd-csv': ['force-psd', '--psd-csv', fifo('p.csv')],
        'estimate CSV': ['estimate', fifo('t.csv'), '--out', str(tmp_path / 'o1')],
        'estimate bag': ['estimate', fifo('t.db3'), '--out', str(tmp_path / 'o2')],
        'validate bag': ['validate', fifo('v.mcap'), '--out', str(tmp_path / 'o3')],
        'replay bag': ['replay', fifo('r.db3'), '--wait', '0'],
        'campaign bag': ['campaign', fifo('c.mcap'), '--out', str(tmp_path / 'o4')],
    }


def test_a_fifo_is_refused_at_once_wherever_an_input_file_is_given(tmp_path):
    cases = _fifo_cases(tmp_path)
    procs = {what: subprocess.Popen(cli_command(*argv), cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                    text=True, start_new_session=True) for what, argv in cases.items()}
    deadline = time.monotonic() + 60
    results = {}
    try:
        for what, proc in procs.items():
            try:
                results[what] = (proc.wait(timeout=max(deadline - time.monotonic(), 0.1)), proc.stderr.read())
            except subprocess.TimeoutExpired:
                results[what] = ('blocked', '')
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
            proc.stdout.close()
            proc.stderr.close()
    for what, (code, err) in results.items():
        assert code == 2, (what, code, err)
        lines = [line for line in err.splitlines() if line.strip()]
        assert len(lines) == 1 and 'FIFO (named pipe)' in lines[0] and 'not a' in lines[0], (what, err)
    assert not any((tmp_path / f'o{i}').exists() for i in range(1, 5)) and not (tmp_path / 'e').exists()


@pytest.mark.parametrize('device', ['/dev/zero', '/dev/urandom'])
def test_a_device_as_config_is_refused_not_read_without_end(device, capsys):
    assert cli('params', '--config', device) == 2
    assert 'a character device, not a regular file' in one_line_error(capsys.readouterr().err)

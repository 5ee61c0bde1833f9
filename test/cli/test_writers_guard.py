"""No command writes into, over or around its inputs: the one output guard, for every writer, --overwrite or not.

Each case names an output that is, lies inside or contains an input (a
recording, a samples CSV, a PSD CSV, a tyre file, a measurement): the command
must refuse it in one line naming both, exit 2, before any work, and leave
every file as it was (snapshots of the folders before and after).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from helpers.bag import cli, make_bag, one_line_error
from helpers.outputs import snapshot, write_samples_bag, write_samples_csv
from helpers.paths import DEFAULT_CONFIG


def _refused(capsys, *args: object) -> str:
    """Run ``tyre-wave ARGS`` in this process; assert exit code 2 and one error line; return it."""
    capsys.readouterr()
    assert cli(*args) == 2
    return one_line_error(capsys.readouterr().err)


def _measured_csv(path: Path, capsys) -> Path:
    capsys.readouterr()
    assert cli('stiffness', '--config', 'config/front_left.yaml', '--quantity', 'hub_force_per_displacement',
               '--log-range', '10', '1000', '12', '--format', 'csv') == 0
    path.write_text(capsys.readouterr().out)
    return path


# ---- estimate: the recording's own folder, a folder inside it, an input named like an output

@pytest.mark.parametrize('overwrite', [False, True])
def test_estimate_never_writes_into_or_over_its_input(tmp_path, capsys, overwrite):
    d = tmp_path / 'D'
    write_samples_bag(d, seconds=6.0)
    inner = tmp_path / 'E' / 'estimates'          # a samples bag whose folder happens to be named "estimates"
    inner.parent.mkdir()
    shutil.copytree(d, inner)
    (tmp_path / 'F').mkdir()
    csv = write_samples_csv(tmp_path / 'F' / 'psd.csv', seconds=6.0)     # a samples CSV named like the output
    before = snapshot(tmp_path)
    extra = ('--overwrite',) if overwrite else ()
    cases = [(d, d, 'is the input bag'), (d, d / 'x', 'lies inside the input bag'),
             (inner, inner.parent, 'estimates is the input bag'), (csv, csv.parent, 'psd.csv is the input CSV')]
    for source, out, needle in cases:
        line = _refused(capsys, 'estimate', source, '--out', out, *extra)
        assert needle in line and str(source) in line, line
        assert snapshot(tmp_path) == before, (source, out)


def test_estimate_beside_its_input_still_works(tmp_path, capsys):
    d = tmp_path / 'D'
    write_samples_bag(d / 'rec', seconds=6.0)
    assert cli('estimate', d / 'rec', '--out', d) == 0
    assert (d / 'estimates' / 'metadata.yaml').is_file() and (d / 'psd.csv').is_file()
    assert not [p for p in d.iterdir() if p.name.startswith('.')]


# ---- validate: the --config, and a single storage file inside its recording's folder

def test_validate_refuses_to_overwrite_its_config_or_write_into_the_recording_folder(tmp_path, capsys):
    bag = make_bag(tmp_path / 'D' / 'bag', 'sqlite3', messages=4, bins=32)
    config = tmp_path / 'C' / 'report.md'          # a tyre file that happens to be named like a report file
    config.parent.mkdir()
    shutil.copy(DEFAULT_CONFIG, config)
    before = snapshot(tmp_path)
    line = _refused(capsys, 'validate', bag, '--config', config, '--out', config.parent, '--overwrite')
    assert 'report.md is --config' in line and str(config) in line, line
    db3 = next(bag.glob('*.db3'))
    line = _refused(capsys, 'validate', db3, '--out', bag / 'out')
    assert 'lies inside the input bag' in line and str(bag) in line, line
    assert snapshot(tmp_path) == before


# ---- replay --record-out and make-example-bag

def test_replay_record_out_in_the_folder_of_a_single_storage_file_is_refused(tmp_path, capsys):
    bag = make_bag(tmp_path / 'bag', 'sqlite3', messages=3, bins=16)
    db3 = next(bag.glob('*.db3'))
    before = snapshot(tmp_path)
    for out, needle in ((bag / 'rec', 'lies inside the input bag'), (bag, 'is the input bag'),
                        (tmp_path, 'contains the input bag')):
        line = _refused(capsys, 'replay', db3, '--record-out', out, '--wait', '0')
        assert needle in line and str(bag) in line and '--record-out' in line, line
    assert snapshot(tmp_path) == before


def test_make_example_bag_never_replaces_its_config(tmp_path, capsys):
    config = tmp_path / 'tyre.yaml'
    shutil.copy(DEFAULT_CONFIG, config)
    before = snapshot(tmp_path)
    line = _refused(capsys, 'make-example-bag', config, '--config', config)
    assert 'is --config' in line and str(config) in line, line
    assert snapshot(tmp_path) == before


# ---- force-psd --out and figures: a folder that holds an input named like an output

def test_force_psd_out_never_overwrites_its_psd_csv_or_config(tmp_path, capsys):
    d = tmp_path / 'D'
    d.mkdir()
    capsys.readouterr()
    assert cli('road-psd', '--class', 'C', '--speed-kmh', '60', '--log-range', '20', '3000', '50',
               '--format', 'csv') == 0
    psd = d / 'force_psd.csv'
    psd.write_text(capsys.readouterr().out)
    config = d / 'bands.csv'
    shutil.copy(DEFAULT_CONFIG, config)
    before = snapshot(tmp_path)
    line = _refused(capsys, 'force-psd', '--psd-csv', psd, '--out', d)
    assert 'force_psd.csv is --psd-csv' in line and str(psd) in line, line
    line = _refused(capsys, 'force-psd', '--config', config, '--road-class', 'C', '--speed-kmh', '60', '--out', d)
    assert 'bands.csv is --config' in line and str(config) in line, line
    assert snapshot(tmp_path) == before
    assert cli('force-psd', '--psd-csv', psd, '--out', tmp_path / 'elsewhere') == 0    # beside it: fine


@pytest.mark.long
def test_figures_never_overwrite_their_config(tmp_path, capsys):
    d = tmp_path / 'D'
    d.mkdir()
    config = d / 'fig03_vertical_stiffness.csv'
    shutil.copy(DEFAULT_CONFIG, config)
    before = snapshot(tmp_path)
    line = _refused(capsys, 'figures', '--config', config, '--out', d, '--only', 'sidewall', '--quiet')
    assert 'fig03_vertical_stiffness.csv is --config' in line and str(config) in line, line
    assert snapshot(tmp_path) == before


# ---- fit --out: the start tyre, a measurement, a link to one

def test_fit_out_never_replaces_an_input(tmp_path, capsys):
    config = tmp_path / 'start.yaml'
    shutil.copy(DEFAULT_CONFIG, config)
    measured = _measured_csv(tmp_path / 'measured.csv', capsys)
    (tmp_path / 'link.yaml').symlink_to(config)
    before = snapshot(tmp_path)
    base = ('fit', '--config', config, '--measured', 'hub_force_per_displacement', measured,
            '--parameter', 'pressure_pa', '--max-evaluations', '3', '--quiet')
    for out, what in ((config, '--config'), (measured, '--measured'), (tmp_path / 'link.yaml', '--config')):
        line = _refused(capsys, *base, '--out', out)
        assert f'is {what}' in line, line
    for extra in (('--starts', '2', '--workers', '1'),):           # the multi-start path too, before any Dask
        line = _refused(capsys, *base, *extra, '--out', config)
        assert 'is --config' in line, line
    assert snapshot(tmp_path) == before


# ---- campaign: an output inside one of the recordings, or one bag's output folder being another bag

def test_campaign_never_writes_into_a_recording(tmp_path, capsys):
    b = tmp_path / 'B'
    for name in ('run0', 'run1'):
        make_bag(b / name, 'sqlite3', messages=3, bins=16)
    before = snapshot(tmp_path)
    line = _refused(capsys, 'campaign', b, '--out', b / 'run0' / 'camp', '--workers', '1', '--no-progress')
    assert 'lies inside the input bag' in line and str(b / 'run0') in line, line
    line = _refused(capsys, 'campaign', b / 'run0', b / 'run1', '--out', b, '--overwrite', '--workers', '1',
                    '--no-progress')
    assert 'is the input bag' in line and str(b / 'run0') in line, line
    other = make_bag(tmp_path / 'A' / 'x', 'sqlite3', messages=3, bins=16)
    config = b / 'campaign.md'                     # a tyre file named like the campaign's report
    shutil.copy(DEFAULT_CONFIG, config)
    before = snapshot(tmp_path)
    line = _refused(capsys, 'campaign', other, '--config', config, '--out', b, '--workers', '1', '--no-progress')
    assert 'campaign.md is --config' in line, line
    assert snapshot(tmp_path) == before

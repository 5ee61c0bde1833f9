"""``tyre-wave campaign`` when its writes fail for real (``RLIMIT_FSIZE``, on the client and the local workers).

A bag whose results cannot be written is a row saying so (its folder left
absent), and the campaign goes on (exit code 1); a report that cannot be
written is one line, exit code 2, and an output folder the campaign made is
removed again.
"""

from __future__ import annotations

import csv

import pytest

from helpers.bag import make_bag
from helpers.outputs import run_limited

#: Over 10 s in all: make test leaves it to .ci/run (and make test-all).
pytestmark = pytest.mark.long


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    root = tmp_path_factory.mktemp('campaign_writes') / 'bags'
    for name in ('a', 'b'):
        make_bag(root / name, 'sqlite3', messages=20, bins=512)        # predictions of about 1 MB each
    return root


def test_bags_whose_results_cannot_be_written_are_rows_and_their_folders_absent(bags, tmp_path):
    out = tmp_path / 'out'
    result = run_limited('campaign', bags, '--out', out, '--workers', '1', '--no-progress', '--no-plots',
                         file_size_bytes=300_000)
    assert result.returncode == 1, result.stderr
    with (out / 'campaign.csv').open(newline='', encoding='utf-8') as fh:
        rows = list(csv.DictReader(fh))
    assert [r['bag'] for r in rows] == [str(bags / 'a'), str(bags / 'b')]
    for r in rows:
        assert 'cannot write the results into' in r['error'] and 'nothing was changed there' in r['error'], r
    assert sorted(p.name for p in out.iterdir()) == ['campaign.csv', 'campaign.md']


def test_a_report_that_cannot_be_written_is_one_line_and_the_new_folder_goes(bags, tmp_path):
    out = tmp_path / 'new' / 'out'
    result = run_limited('campaign', bags, '--out', out, '--workers', '1', '--no-progress', file_size_bytes=200)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 2 and 'Traceback' not in result.stderr, result.stderr
    assert all(line.startswith('campaign: ') for line in lines[:-1]), result.stderr      # its progress lines
    assert lines[-1].startswith(f'tyre-wave campaign: error: cannot write the campaign report into {out} (File '
                                'too large)'), lines[-1]
    assert not (tmp_path / 'new').exists()

"""``replay --record-out`` against the real node: SIGTERM stops it as Ctrl-C does, a failed write is one line.

SIGTERM killed replay outright before (rclpy installs no signal handler for
replay's own context, and SIGTERM's default is to die): no message, and a
hidden ``.rec.partial-*`` bag left behind.  Now it is exit code 143 with one
line and nothing left, like Ctrl-C (130).  The node keeps serving either way.
"""

from __future__ import annotations

import signal
import subprocess
import time

import pytest

from helpers.bag import make_bag, run_cli
from helpers.outputs import cli_command, error_line, run_limited, snapshot, tmpfs, wait_for
from helpers.paths import DEFAULT_CONFIG, REPO

pytestmark = [pytest.mark.ros, pytest.mark.long]

EXACT = ('-p', 'surrogate.enabled:=false')


@pytest.mark.parametrize(('sent', 'code', 'word'), [(signal.SIGTERM, 143, 'terminated'),
                                                    (signal.SIGINT, 130, 'interrupted')])
def test_a_signal_while_recording_stops_replay_cleanly(tmp_path, start_node, sent, code, word):
    bag = make_bag(tmp_path / 'example', 'sqlite3', messages=200, bins=128)     # 20 s at the recorded rate
    node = start_node('--params-file', str(DEFAULT_CONFIG), *EXACT)
    record = tmp_path / 'rec'
    before = snapshot(tmp_path)
    proc = subprocess.Popen(cli_command('replay', bag, '--record-out', record, '--wait', '60'), cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # The hidden bag appears once the node is matched; then messages and answers are being recorded.
        wait_for(lambda: any(p.name.startswith('.rec.partial-') for p in tmp_path.iterdir()), proc,
                 what='the recording to start')
        time.sleep(1.5)
        assert proc.poll() is None
        proc.send_signal(sent)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == code, (out, err)
    lines = [line for line in err.splitlines() if line.strip()]
    assert lines == [f'tyre-wave replay: {word}'], err
    assert snapshot(tmp_path) == before, sorted(p.name for p in tmp_path.iterdir())
    assert node.proc.poll() is None, node.output()          # the node was not disturbed
    assert node.stop() == 0, node.output()


@pytest.mark.parametrize('storage', ['sqlite3', 'mcap'])
def test_a_file_size_limit_while_recording_is_one_line_and_leaves_nothing(tmp_path, start_node, storage):
    bag = make_bag(tmp_path / 'example', 'sqlite3', messages=60, bins=1024)      # a recording of about 8 MB
    node = start_node('--params-file', str(DEFAULT_CONFIG), *EXACT)
    out = tmp_path / 'new'
    result = run_limited('replay', bag, '--rate', '0', '--record-out', out / 'rec', '--storage', storage,
                         '--wait', '60', file_size_bytes=4 << 20)
    line = error_line(result)
    assert 'cannot write the bag rec into' in line and 'nothing was changed there' in line, line
    assert not out.exists(), snapshot(out)
    assert node.stop() == 0, node.output()


def test_a_full_disk_while_recording_is_one_line_and_leaves_nothing(tmp_path, start_node):
    bag = make_bag(tmp_path / 'example', 'sqlite3', messages=60, bins=1024)
    node = start_node('--params-file', str(DEFAULT_CONFIG), *EXACT)
    with tmpfs(tmp_path / 'fs', '1m') as mount:
        line = error_line(run_cli('replay', str(bag), '--rate', '0', '--record-out', str(mount / 'rec'),
                                  '--wait', '60'))
        assert 'cannot write the bag rec' in line and ('database or disk is full' in line
                                                      or 'No space left on device' in line), line
        assert list(mount.iterdir()) == []
    assert node.stop() == 0, node.output()

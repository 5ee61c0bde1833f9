"""core.safe_files: non-regular files refused at once, and the one YAML loader's rule that each key appears once.

A FIFO given where a file is read would block for ever (opening it waits for a
writer); a device would be read without end.  The reads run in a thread with a
deadline, so that a regression fails instead of hanging the test run.
"""

from __future__ import annotations

import os
import socket
import threading
from pathlib import Path

import pytest
import yaml

from tyre_wave_ros.core.safe_files import InputFileError, open_input_file, parse_yaml_text, read_text_file, yaml_loader

DEADLINE_S = 10.0


def _within_deadline(function, *args):
    """Return ``function(*args)``'s result or exception, failing the test if it does not return in time."""
    outcome: dict[str, object] = {}

    def run() -> None:
        try:
            outcome['value'] = function(*args)
        except BaseException as exc:  # noqa: BLE001 - handed to the test
            outcome['error'] = exc

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(DEADLINE_S)
    if thread.is_alive():
        with open(args[0], 'wb'):     # a FIFO: give the blocked open its writer, so the thread can end
            pass
        pytest.fail(f'{function.__name__}{args} blocked for more than {DEADLINE_S:g} s')
    return outcome


@pytest.fixture
def fifo(tmp_path: Path) -> Path:
    path = tmp_path / 'pipe.yaml'
    os.mkfifo(path)
    return path


@pytest.mark.parametrize('reader', [read_text_file, open_input_file])
def test_a_fifo_is_refused_at_once(fifo, reader):
    outcome = _within_deadline(reader, fifo, 'tyre parameter file')
    error = outcome.get('error')
    assert isinstance(error, InputFileError), outcome
    assert str(error) == (f'{fifo}: tyre parameter file is a FIFO (named pipe), not a regular file; refused '
                          '(give a file)')


def test_devices_folders_and_sockets_are_refused(tmp_path):
    with socket.socket(socket.AF_UNIX) as sock:
        sock.bind(str(tmp_path / 'sock'))
        for path, kind in (('/dev/zero', 'a character device'), (str(tmp_path), 'a folder'),
                           (str(tmp_path / 'sock'), 'a socket')):
            outcome = _within_deadline(read_text_file, path, 'spectrum CSV')
            error = outcome.get('error')
            assert isinstance(error, InputFileError), (path, outcome)
            assert f'spectrum CSV is {kind}, not a regular file' in str(error), error


def test_regular_files_and_links_to_them_still_read(tmp_path):
    path = tmp_path / 'a.csv'
    path.write_text('frequency_hz,real_m,imag_m\n1,2,3\n', encoding='utf-8')
    (tmp_path / 'link.csv').symlink_to(path)
    assert read_text_file(tmp_path / 'link.csv') == path.read_text()
    with open_input_file(path) as stream:
        assert stream.read() == path.read_bytes()


# ---- duplicate keys

def test_a_key_given_twice_is_refused_naming_it_the_file_and_both_lines():
    text = 'tyre_wave_node:\n  ros__parameters:\n    pressure_pa: 2.0e5\n    belt:\n      radius_m: 0.3\n' \
           '    pressure_pa: 3.0e5\n'
    with pytest.raises(InputFileError) as caught:
        parse_yaml_text(text, 'front.yaml')
    assert str(caught.value) == ("front.yaml:6:5: not valid YAML (key 'pressure_pa' is given twice, first on "
                                 'line 3; each key may appear once)')


def test_duplicates_are_found_at_every_depth_and_in_flow_mappings():
    for text, key, line in (('a: 1\na: 2\n', 'a', 2), ('x:\n  y: {b: 1, b: 2}\n', 'b', 2),
                            ('- {c: 1}\n- c: 1\n  c: 1\n', 'c', 3), ('n:\n  n: 1\n  m: 2\n  n: 3\n', 'n', 4)):
        with pytest.raises(InputFileError, match=f"{line}:.*key '{key}' is given twice"):
            parse_yaml_text(text, 'f.yaml')


def test_keys_equal_in_python_collide_distinct_ones_stay_and_merges_may_override():
    with pytest.raises(InputFileError, match="2:1: .*key 1.0 is given twice, first on line 1"):
        parse_yaml_text('1: a\n1.0: b\n', 'f.yaml')         # one dict key: the first value would be lost
    assert yaml.load('1: a\n"1": b\n', Loader=yaml_loader()) == {1: 'a', '1': 'b'}
    assert yaml.load('x:\n  <<: {a: 1, b: 2}\n  a: 3\n', Loader=yaml_loader()) == {'x': {'a': 3, 'b': 2}}
    assert yaml.load('a: 1\nb: {a: 1}\n', Loader=yaml_loader()) == {'a': 1, 'b': {'a': 1}}

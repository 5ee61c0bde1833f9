"""Every exception class of the package derives from TyreWaveError, and the value errors stay ValueErrors."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

from tyre_wave_ros.core import TyreWaveError

PACKAGE = Path(__file__).resolve().parents[2] / 'tyre_wave_ros'
#: Raised to stop the process like KeyboardInterrupt, not an error: a BaseException on purpose.
NOT_ERRORS = {'tyre_wave_ros.process.shutdown_signals.Terminated'}
#: Needs packages that a model-only install may lack; imported only if they are there.
OPTIONAL = ('rosbags', 'dask', 'distributed', 'rclpy', 'matplotlib')


def _exception_classes() -> list[tuple[str, str]]:
    found = []
    for path in sorted(PACKAGE.rglob('*.py')):
        tree = ast.parse(path.read_text())
        module = '.'.join(path.relative_to(PACKAGE.parent).with_suffix('').parts).removesuffix('.__init__')
        for node in tree.body:
            if isinstance(node, ast.ClassDef) and (node.name.endswith(('Error', 'Failed', 'Cancelled'))
                                                   or node.name == 'Terminated'):
                found.append((module, node.name))
    return found


CLASSES = _exception_classes()


def test_the_scan_finds_the_known_classes():
    names = {name for _, name in CLASSES}
    assert {'ParameterError', 'BagError', 'CliError', 'SignalError', 'SpectrumError', 'EngineError'} <= names
    assert len(CLASSES) >= 15


@pytest.mark.parametrize(('module', 'name'), CLASSES, ids=[f'{m}.{n}' for m, n in CLASSES])
def test_every_project_exception_is_a_tyre_wave_error(module, name):
    try:
        cls = getattr(importlib.import_module(module), name)
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.split('.')[0] in OPTIONAL:
            pytest.skip(f'{module} needs {exc.name}')
        raise
    if f'{module}.{name}' in NOT_ERRORS:
        assert not issubclass(cls, Exception)
        return
    assert issubclass(cls, TyreWaveError), f'{module}.{name} does not derive from TyreWaveError'


def test_value_errors_stay_value_errors():
    from tyre_wave_ros.core.safe_files import InputFileError
    from tyre_wave_ros.model.parameters import ParameterError
    from tyre_wave_ros.model.quantities import QuantityError
    from tyre_wave_ros.ros.conversions import SpectrumError
    from tyre_wave_ros.signal.errors import SignalError

    for cls in (ParameterError, QuantityError, SignalError, SpectrumError, InputFileError):
        assert issubclass(cls, ValueError) and issubclass(cls, TyreWaveError), cls


def test_the_cli_prints_any_project_error_as_one_line(capsys, monkeypatch):
    from tyre_wave_ros.cli import main as cli
    from tyre_wave_ros.model.parameters import ParameterError

    def fail(args):
        raise ParameterError('parameter pressure_pa: 1e9 is outside [5e4, 6e5] Pa')

    parser = cli.build_parser()
    args = parser.parse_args(['params'])
    monkeypatch.setattr(cli, 'build_parser', lambda: parser)
    monkeypatch.setattr(args, 'handler', fail, raising=False)
    monkeypatch.setattr(parser, 'parse_args', lambda argv=None: args)
    assert cli.main(['params']) == 2
    err = capsys.readouterr().err
    assert err == 'tyre-wave params: error: parameter pressure_pa: 1e9 is outside [5e4, 6e5] Pa\n'

"""Regression tests of issue 10 points 3, 7, 8, 9 (model and CLI side) and issue 9 point 12.

Each test reproduces one defect found by the bad-input campaign: a traceback, a
non-finite answer, an unbounded parse or a warning on stderr.  The CLI rule is
that every run either exits 0 with a finite answer or exits 2 with exactly one
line on stderr and no traceback.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from helpers.paths import DEFAULT_CONFIG, REPO
from tyre_wave_ros.cli.arguments import CliError
from tyre_wave_ros.cli.main import main
from tyre_wave_ros.model import default_tyre, quantities
from tyre_wave_ros.model.parameters import (
    PARAMETER_SPECS,
    ParameterError,
    TyreParameters,
    is_node_only_parameter,
    load_tyre_yaml,
    read_parameter_yaml,
    spec_by_name,
)

#: A tyre whose radial-balance belt tension has no solution (found by sampling the schema):
#: the model raised a bare ValueError at evaluation time.
INCONSISTENT_TYRE = {'sidewall.length_m': 0.215, 'sidewall.half_angle_rad': 0.07, 'belt.radius_m': 0.501,
                     'belt.axial_stiffness_circumferential_n_per_m': 1.96e4, 'cavity.adiabatic_index': 1.96}
#: A (stiff, light) side-wall whose six-wave boundary matrix is numerically singular at 1e-6 Hz
#: (reciprocal condition number about 2e-15 < SINGULAR_RCOND): SidewallSingularError before.
SINGULAR_WAVE_BASIS = {'sidewall.shear_modulus_pa': 1e11, 'sidewall.axial_stiffness_n_per_m': 1e11,
                       'sidewall.mass_per_area_kg_per_m2': 1e-3}


def run_cli(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    """``tyre-wave ARGS`` in a subprocess (real stderr, real exit code)."""
    code = 'import sys\nfrom tyre_wave_ros.cli.main import main\nsys.exit(main(sys.argv[1:]))'
    return subprocess.run([sys.executable, '-c', code, *args], capture_output=True, text=True, cwd=REPO,
                          timeout=timeout, env=dict(os.environ))


def run_here(*args: str) -> SimpleNamespace:
    """``tyre-wave ARGS`` in this process with every warning turned into an error (so none can reach stderr)."""
    import contextlib
    import io

    out, err = io.StringIO(), io.StringIO()
    with warnings.catch_warnings(), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        warnings.simplefilter('error')
        try:
            rc = main(list(args))
        except SystemExit as exc:
            rc = exc.code
    return SimpleNamespace(returncode=rc, stdout=out.getvalue(), stderr=err.getvalue())


def assert_one_line_error(result: subprocess.CompletedProcess, *fragments: str) -> str:
    assert result.returncode == 2, (result.returncode, result.stderr)
    assert 'Traceback' not in result.stderr and 'warning' not in result.stderr.lower(), result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


def in_process(argv: list[str], capsys) -> tuple[int, str, str]:
    try:
        rc = main(argv)
    except SystemExit as exc:   # argparse
        rc = exc.code
    out = capsys.readouterr()
    return rc, out.out, out.err


# ---------------------------------------------------------------------------
# Issue 10 point 7: the valid frequency range, refused outside, working inside
# ---------------------------------------------------------------------------

OUTSIDE = [5e-324, 1e-300, 1e-10, 9.99e-7, 1.0000001e6, 1e30, 1e40, 1e300, float('inf'), float('nan'), -1.0, -1e-6]
INSIDE = [0.0, 1e-6, 1e-5, 1e-3, 0.1, 1.0, 10.0, 100.0, 1e3, 1e4, 1e5, 1e6]


@pytest.mark.parametrize('f', OUTSIDE)
def test_frequencies_outside_the_range_are_refused_naming_field_and_range(f):
    with pytest.raises(quantities.QuantityError) as info:
        quantities.validate_frequencies([10.0, f])
    text = str(info.value)
    assert text.startswith('frequencies_hz[1] = ') and 'from 1e-06 to 1e+06 Hz' in text and '0 Hz' in text, text
    # The node's and the bag tools' rule is the same function, raised as SpectrumError.
    from tyre_wave_ros.ros.conversions import SpectrumError, check_frequencies

    with pytest.raises(SpectrumError, match=r'frequencies_hz\[1\] = .* from 1e-06 to 1e\+06 Hz'):
        check_frequencies(np.array([10.0, f]))


def test_range_constants_are_the_documented_ones():
    assert quantities.MIN_FREQUENCY_HZ == 1e-6 and quantities.MAX_FREQUENCY_HZ == 1e6
    np.testing.assert_array_equal(quantities.validate_frequencies(INSIDE), INSIDE)
    assert '1e-6 Hz to 1e6 Hz' in (REPO / 'docs' / 'parameters.md').read_text()


def test_every_quantity_is_finite_and_silent_over_the_whole_range():
    # Before: side-wall quantities raised SidewallSingularError below 1e-9 Hz, and numpy warned at 1e6 Hz.
    tyre = default_tyre()
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        for name in quantities.names():
            values, _ = quantities.evaluate(name, tyre, INSIDE)
            assert np.isfinite(values).all(), name


@pytest.mark.parametrize('name', ['sidewall_vertical_input', 'sidewall_horizontal_transfer',
                                  'hub_force_per_displacement', 'sidewall_circumferential_input'])
def test_the_lowest_frequency_is_the_static_limit(name):
    # Physics: at 1e-6 Hz the inertia terms are mu_s omega^2 l_s^2 / A_s = 8e-19 of the stiffness terms, so the
    # value equals the exact 0 Hz one far below this tolerance (the range starts where the static limit has taken over).
    values, _ = quantities.evaluate(name, default_tyre(), [0.0, 1e-6])
    np.testing.assert_allclose(values[1], values[0], rtol=1e-9)


def test_sidewall_falls_back_to_the_state_space_solution_where_the_wave_basis_is_singular():
    from tyre_wave_ros.model.sidewall import sidewall_stiffness_matrices, state_space_stiffness_matrices

    sw = TyreParameters.from_flat(SINGULAR_WAVE_BASIS).sidewall
    f = np.array([0.0, 1e-6, 1e-3])
    got = sidewall_stiffness_matrices(sw, f)      # before: SidewallSingularError at 1e-06 Hz
    reference = state_space_stiffness_matrices(sw, f)
    np.testing.assert_allclose(got.input_n_per_m2, reference.input_n_per_m2, rtol=1e-9)
    np.testing.assert_allclose(got.transfer_n_per_m2, reference.transfer_n_per_m2, rtol=1e-9)


def test_the_state_space_fallback_is_bounded_in_memory():
    # A 0.1 mm, 1 m side-wall (both admissible) needs about 5000 matrix-exponential pieces at 0 Hz: a 14 GB
    # block matrix before.  Now a reasoned refusal, at once.
    tyre = TyreParameters.from_flat({'sidewall.thickness_m': 1e-4, 'sidewall.length_m': 1.0})
    with pytest.raises(quantities.QuantityEvaluationError, match=r'at 0 Hz: .* would need \d+ pieces'):
        quantities.evaluate('sidewall_vertical_input', tyre, [0.0, 10.0])


@pytest.mark.parametrize(('quantity', 'f'), [('sidewall_vertical_input', '1e-10'), ('sidewall_vertical_input', '1e30'),
                                             ('hub_force_per_displacement', '1e40'),
                                             ('sidewall_horizontal_input', '5e-324')])
def test_cli_refuses_frequencies_outside_the_range_in_one_line(quantity, f, capsys):
    rc, out, err = in_process(['stiffness', '--quantity', quantity, '--frequencies-hz', '10', f], capsys)
    assert rc == 2 and out == ''
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith('tyre-wave stiffness: error: --frequencies-hz[1] = '), err
    assert 'from 1e-06 to 1e+06 Hz' in lines[0]


# ---------------------------------------------------------------------------
# Issue 10 point 3: a non-finite result is an error with a reason
# ---------------------------------------------------------------------------

def test_wavenumber_at_1e300_hz_is_refused_not_nan(capsys):
    # Before: sidewall_wavenumber_root1 at 1e300 Hz answered NaN with success.
    rc, out, err = in_process(['stiffness', '--quantity', 'sidewall_wavenumber_root1', '--frequencies-hz', '1e300'],
                              capsys)
    assert rc == 2 and out == '' and len(err.splitlines()) == 1 and '1e+300 Hz is not allowed' in err


def test_a_non_finite_model_value_is_an_evaluation_error(monkeypatch):
    q = quantities.get('sidewall_vertical_input')

    def half_nan(tyre, f):
        out = q.function(tyre, f)
        out[1] = complex('nan+1j')
        return out

    monkeypatch.setitem(quantities._REGISTRY, q.name, quantities.Quantity(q.name, q.unit, q.description, half_nan))
    with pytest.raises(quantities.QuantityEvaluationError, match=r'not finite at frequencies_hz\[1\] = 20 Hz'):
        quantities.evaluate(q.name, default_tyre(), [10.0, 20.0])


def test_a_model_failure_is_an_evaluation_error_and_one_cli_line(tmp_path, capsys):
    tyre = TyreParameters.from_flat(INCONSISTENT_TYRE)
    with pytest.raises(quantities.QuantityEvaluationError, match='hub_force_per_displacement: the model cannot be '
                                                                 'evaluated for this tyre.*radial_balance'):
        quantities.evaluate('hub_force_per_displacement', tyre, [10.0])
    from tyre_wave_ros.model.parameters import dump_tyre_yaml

    config = tmp_path / 'odd.yaml'
    dump_tyre_yaml(tyre, config)
    rc, out, err = in_process(['stiffness', '--config', str(config), '--quantity', 'hub_force_per_displacement',
                               '--frequencies-hz', '10'], capsys)
    assert rc == 2 and out == '' and len(err.splitlines()) == 1 and 'radial_balance' in err, err


def test_figures_for_a_tyre_without_an_answer_is_one_line(tmp_path):
    from tyre_wave_ros.model.parameters import dump_tyre_yaml

    config = tmp_path / 'odd.yaml'
    dump_tyre_yaml(TyreParameters.from_flat(INCONSISTENT_TYRE), config)
    result = run_here('figures', '--config', str(config), '--out', str(tmp_path / 'figs'), '--only', 'tyre', '--quiet')
    assert_one_line_error(result, 'the model cannot draw the figures for this tyre', 'radial_balance')


def test_example_bag_for_a_tyre_without_an_answer_is_one_line(tmp_path):
    from tyre_wave_ros.model.parameters import dump_tyre_yaml

    config = tmp_path / 'odd.yaml'
    dump_tyre_yaml(TyreParameters.from_flat(INCONSISTENT_TYRE), config)
    result = run_here('make-example-bag', str(tmp_path / 'ex'), '--config', str(config), '--messages', '2',
                      '--bins', '4')
    assert_one_line_error(result, 'the model cannot compute the example for this tyre', 'radial_balance')
    assert not (tmp_path / 'ex').exists()


def hub_force_answer(value: complex) -> SimpleNamespace:
    from tyre_wave_ros.ros.conversions import HUB_FORCE_FIELDS

    def spectrum(v):
        return SimpleNamespace(real=np.array([1.0, v.real]), imag=np.array([0.0, v.imag]))

    msg = SimpleNamespace(frequencies_hz=np.array([10.0, 20.0]),
                          header=SimpleNamespace(frame_id='x', stamp=SimpleNamespace(sec=0, nanosec=0)))
    for name, _ in HUB_FORCE_FIELDS:
        setattr(msg, name, spectrum(value if name == 'total_n' else 1.0 + 0j))
    return msg


def test_send_spectrum_refuses_a_non_finite_answer(capsys):
    # Before: send-spectrum printed nan and exited 0 for a 1e305 m displacement.
    from tyre_wave_ros.cli.ros import _print_hub_force

    with warnings.catch_warnings():
        warnings.simplefilter('error')
        for bad in (complex('nan'), complex('inf'), complex(1.0, float('-inf'))):
            with pytest.raises(CliError, match=r'non-finite hub force: total_n\[1\] .* at 20 Hz'):
                _print_hub_force(hub_force_answer(bad), 'total_n', 'table')
            assert capsys.readouterr().out == ''
    _print_hub_force(hub_force_answer(2.0 + 0j), 'all', 'json')
    assert json.loads(capsys.readouterr().out)['components']['total_n']['real'] == [1.0, 2.0]


@pytest.fixture(scope='module')
def node(ros_domain_id):
    from helpers.node import managed_node

    yield from managed_node(['--params-file', str(DEFAULT_CONFIG)], '/hardening')


@pytest.mark.ros
@pytest.mark.slow
def test_the_node_refuses_frequencies_outside_the_range_with_the_reason(node):
    """Before: 'internal error' (SidewallSingularError) at 1e-10 Hz, NaN with success=true at 1e300 Hz."""
    from helpers.node import RosClient

    ros = RosClient('hardening_client')
    try:
        for quantity, f in (('sidewall_vertical_input', 1e-10), ('sidewall_vertical_input', 1e30),
                            ('hub_force_per_displacement', 1e40), ('sidewall_wavenumber_root1', 1e300),
                            ('sidewall_horizontal_input', 5e-324)):
            response = ros.stiffness('/hardening', quantity, [10.0, f], node)
            assert not response.success, (quantity, f)
            assert response.message.startswith('frequencies_hz[1] = ') and 'from 1e-06 to 1e+06 Hz' in \
                response.message, response.message
        inside = ros.stiffness('/hardening', 'sidewall_vertical_input', [0.0, 1e-6, 1e6], node)
        assert inside.success and np.isfinite(np.asarray(inside.value.real)).all(), inside.message
    finally:
        ros.close()


@pytest.mark.ros
@pytest.mark.slow
def test_send_spectrum_with_a_huge_displacement_exits_non_zero_in_one_line(tmp_path, node):
    """Against the real node: the answer overflows (or the node refuses it); either way exit 2, one line."""
    csv = tmp_path / 'huge.csv'
    csv.write_text('frequency_hz,real_m,imag_m\n10,1e305,1e305\n20,1e305,0\n')
    result = run_cli('send-spectrum', '--csv', str(csv), '--namespace', '/hardening', '--timeout', '3')   # 3 s
    assert_one_line_error(result, 'tyre-wave send-spectrum: error: ')


# ---------------------------------------------------------------------------
# Issue 10 point 8: bad encodings and YAML aliases
# ---------------------------------------------------------------------------

BOMB = ('a: &a ["x","x","x","x","x","x","x","x","x"]\n'
        + ''.join(f'{c}: &{c} [{",".join(["*" + p] * 9)}]\n' for p, c in zip('abcdefgh', 'bcdefghi', strict=True))
        + 'tyre_wave_node:\n  ros__parameters:\n    tyre_name: *i\n')


def test_a_yaml_alias_bomb_is_refused_at_the_first_alias(tmp_path):
    # Before: 45 s and 3 GB, then MemoryError.  9 levels of 9-fold aliases would be 9^9 = 3.9e8 strings.
    path = tmp_path / 'bomb.yaml'
    path.write_text(BOMB)
    with pytest.raises(ParameterError, match=r'bomb.yaml:2:\d+: not valid YAML \(YAML alias \*a is not allowed'):
        load_tyre_yaml(path)
    assert_one_line_error(run_here('params', '--config', str(path)), 'YAML alias *a is not allowed')


def test_a_harmless_alias_is_refused_too_and_plain_files_still_load(tmp_path):
    path = tmp_path / 'alias.yaml'
    path.write_text('tyre_wave_node:\n  ros__parameters:\n    pressure_pa: &p 150000.0\n    cavity:\n'
                    '      ambient_pressure_pa: *p\n')
    with pytest.raises(ParameterError, match='alias'):
        load_tyre_yaml(path)
    assert load_tyre_yaml(DEFAULT_CONFIG) == default_tyre()


def test_deep_nesting_is_refused_in_one_line(tmp_path):
    path = tmp_path / 'deep.yaml'
    path.write_text('x: ' + '[' * 100_000 + ']' * 100_000 + '\n')
    with pytest.raises(ParameterError, match='nested deeper than 64 levels'):
        read_parameter_yaml(path)


def test_a_yaml_syntax_error_names_line_and_column(tmp_path):
    path = tmp_path / 'syntax.yaml'
    path.write_text('tyre_wave_node:\n  ros__parameters:\n    pressure_pa: [1,\n')
    with pytest.raises(ParameterError, match=r'syntax.yaml:4:1: not valid YAML'):
        load_tyre_yaml(path)


def test_a_too_large_parameter_file_is_refused_before_parsing(tmp_path):
    path = tmp_path / 'big.yaml'
    path.write_text('tyre_wave_node:\n  ros__parameters:\n' + ''.join(f'    k{i}: {i}\n' for i in range(80_000)))
    with pytest.raises(ParameterError, match='larger than 262144 bytes'):   # the node's bound too (256 kB)
        load_tyre_yaml(path)


LATIN1_CONFIG = b'tyre_wave_node:\n  ros__parameters:\n    tyre_name: "Pneu \xe9t\xe9"\n'


def test_a_non_utf8_config_is_one_line(tmp_path):
    # Before: UnicodeDecodeError traceback.
    path = tmp_path / 'latin1.yaml'
    path.write_bytes(LATIN1_CONFIG)
    assert_one_line_error(run_here('params', '--config', str(path)), str(path),
                          'not UTF-8 text (byte 0xe9 at offset 56, line 3)')


def test_a_non_utf8_csv_is_one_line(tmp_path, capsys):
    path = tmp_path / 'latin1.csv'
    path.write_bytes(b'frequency_hz,real_m,imag_m\n10,1e-4,0\n# mesur\xe9\n')
    rc, out, err = in_process(['send-spectrum', '--csv', str(path), '--timeout', '1'], capsys)
    assert rc == 2 and 'not UTF-8 text (byte 0xe9' in err and len(err.splitlines()) == 1, err
    fit_csv = tmp_path / 'fit.csv'
    fit_csv.write_bytes(b'frequency_hz,real,imag\n10,1e6,0\n\xff\n')
    rc, out, err = in_process(['fit', '--measured', 'sidewall_vertical_input', str(fit_csv), '--parameter',
                               'pressure_pa', '--quiet'], capsys)
    assert rc == 2 and 'not UTF-8 text (byte 0xff' in err and len(err.splitlines()) == 1, err


def test_a_utf8_byte_order_mark_is_fine(tmp_path):
    path = tmp_path / 'bom.yaml'
    path.write_bytes(b'\xef\xbb\xbf' + DEFAULT_CONFIG.read_bytes())
    assert load_tyre_yaml(path) == load_tyre_yaml(DEFAULT_CONFIG)


# ---------------------------------------------------------------------------
# Issue 10 point 9: no numpy RuntimeWarning on stderr
# ---------------------------------------------------------------------------

@pytest.mark.parametrize('args', [
    ['stiffness', '--quantity', 'sidewall_vertical_input', '--log-range', '1', 'inf', '10'],
    ['stiffness', '--quantity', 'sidewall_vertical_input', '--log-range', 'nan', '10', '10'],
    ['stiffness', '--quantity', 'hub_force_per_displacement', '--log-range', '1', '1e30', '10'],
    ['stiffness', '--quantity', 'sidewall_vertical_input', '--frequencies-hz', '1e30'],
], ids=['log_range_inf', 'log_range_nan', 'log_range_1e30', 'bin_1e30'])
def test_no_runtime_warning_on_stderr(args):
    # Before: "RuntimeWarning: overflow/invalid value" lines before the error or the output.
    assert_one_line_error(run_here(*args), 'tyre-wave stiffness: error: ')


def test_validate_skips_a_1e30_hz_bin_without_warnings(tmp_path):
    from helpers.bag import write_bag
    from tyre_wave_ros.bag.typestore import typestore

    store = typestore()
    dmsg = store.types['tyre_wave_interfaces/msg/DisplacementSpectrum']
    header = store.types['std_msgs/msg/Header']
    stamp = store.types['builtin_interfaces/msg/Time']
    spectrum = store.types['tyre_wave_interfaces/msg/ComplexSpectrum']

    def message(i, freqs):
        f = np.asarray(freqs, dtype=float)
        return dmsg(header=header(stamp=stamp(sec=i, nanosec=0), frame_id='w'), frequencies_hz=f,
                    displacement_m=spectrum(real=np.full(f.size, 1e-4), imag=np.zeros(f.size)))

    bag = write_bag(tmp_path / 'in', '/contact_patch/displacement_spectrum',
                    'tyre_wave_interfaces/msg/DisplacementSpectrum',
                    [(1_000_000_000, message(1, [10.0, 100.0])), (2_000_000_000, message(2, [10.0, 1e30]))])
    result = run_here('validate', str(bag), '--out', str(tmp_path / 'report'), '--no-plots', '--no-progress')
    assert 'Warning' not in result.stderr and 'Traceback' not in result.stderr, result.stderr
    assert result.returncode == 0, result.stderr
    assert '1 skipped' in result.stdout, result.stdout
    strict = run_here('validate', str(bag), '--out', str(tmp_path / 'report2'), '--no-plots', '--no-progress',
                     '--strict')
    assert_one_line_error(strict, '1e+30 Hz is not allowed')


# ---------------------------------------------------------------------------
# Issue 9 point 12: no traceback anywhere in the CLI
# ---------------------------------------------------------------------------

@pytest.fixture
def measured_csv(tmp_path) -> Path:
    path = tmp_path / 'measured.csv'
    values, _ = quantities.evaluate('sidewall_vertical_input', default_tyre(), [50.0, 100.0, 200.0, 500.0])
    path.write_text('frequency_hz,real,imag\n' + ''.join(f'{f},{v.real!r},{v.imag!r}\n' for f, v in
                                                         zip([50, 100, 200, 500], values, strict=True)))
    return path


def test_fit_checks_the_output_folder_before_fitting(tmp_path, measured_csv, monkeypatch, capsys):
    # Before: the whole fit ran, then dump_tyre_yaml raised FileNotFoundError (a traceback).
    import tyre_wave_ros.model.fitting as fitting

    def must_not_run(*args, **kwargs):
        raise AssertionError('the fit ran although --out cannot be written')

    monkeypatch.setattr(fitting, 'fit_tyre', must_not_run)
    monkeypatch.chdir(tmp_path)
    for out, needle in (('results/x.yaml', 'the folder results does not exist'), ('.', 'is a folder')):
        rc, _, err = in_process(['fit', '--measured', 'sidewall_vertical_input', str(measured_csv), '--parameter',
                                 'pressure_pa', '--out', out, '--quiet'], capsys)
        assert rc == 2 and needle in err and len(err.splitlines()) == 1, err
    result = run_here('fit', '--measured', 'sidewall_vertical_input', str(measured_csv), '--parameter', 'pressure_pa',
                      '--out', str(tmp_path / 'results' / 'x.yaml'))
    assert_one_line_error(result, f'--out {tmp_path / "results" / "x.yaml"}: the folder', 'does not exist')


def test_fit_max_evaluations_zero_is_one_line(measured_csv):
    # Before: scipy's ValueError traceback ("max_nfev must be None or positive integer").
    result = run_cli('fit', '--measured', 'sidewall_vertical_input', str(measured_csv), '--parameter', 'pressure_pa',
                     '--max-evaluations', '0')
    assert_one_line_error(result, 'argument --max-evaluations: expected a whole number >= 1, got 0')


def test_bag_commands_without_rosbags_are_one_line():
    # Before: ModuleNotFoundError traceback from the handler's import.  One fresh process without rosbags runs
    # the three bag commands and reports each exit code and stderr.
    code = """
import contextlib, io, json, sys
sys.modules['rosbags'] = None
from tyre_wave_ros.cli.main import main
results = []
for argv in (['validate', 'some.bag', '--out', 'r'], ['replay', 'some.bag'], ['make-example-bag', 'x']):
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = main(argv)
    results.append([rc, err.getvalue()])
print(json.dumps(results))
"""
    child = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert child.returncode == 0 and child.stderr == '', child.stderr
    for rc, err in json.loads(child.stdout):
        assert_one_line_error(SimpleNamespace(returncode=rc, stderr=err), 'needs rosbags', 'make setup')


def test_validate_out_naming_a_file_is_one_line(tmp_path):
    target = tmp_path / 'afile'
    target.write_text('keep me\n')
    result = run_here('validate', str(tmp_path / 'no_bag'), '--out', str(target))
    assert_one_line_error(result, f'--out {target} is a file')
    assert target.read_text() == 'keep me\n'


NODE_SETTINGS_FILE = """\
tyre_wave_node:
  ros__parameters:
    tyre_name: front left
    pressure_pa: 210000
    qos_depth: 50
    max_frequencies: 4096
    cache_size: 4
    diagnostics_period_s: 2.0
    use_sim_time: false
    start_type_description_service: true
    qos_overrides:
      /contact_patch/displacement_spectrum:
        subscription:
          reliability: best_effort
          depth: 20
"""


def test_node_settings_in_a_params_file_are_ignored_by_every_cli_command(tmp_path, capsys):
    path = tmp_path / 'wheel.yaml'
    path.write_text(NODE_SETTINGS_FILE)
    tyre = load_tyre_yaml(path)
    assert tyre == default_tyre().replace(tyre_name='front left', pressure_pa=210000.0)
    for argv in (['params', '--config', str(path)],
                 ['stiffness', '--config', str(path), '--quantity', 'sidewall_vertical_input',
                  '--frequencies-hz', '1']):
        rc, out, err = in_process(argv, capsys)
        assert rc == 0 and err == '', err
    # A typo is still an error.
    path.write_text(NODE_SETTINGS_FILE.replace('qos_depth', 'qos_dept'))
    with pytest.raises(ParameterError, match="unknown parameter 'qos_dept'"):
        load_tyre_yaml(path)


def test_every_node_setting_is_known_to_the_library():
    node = pytest.importorskip('tyre_wave_ros.ros.tyre_node')
    for name in node.NODE_SETTINGS:
        assert is_node_only_parameter(name), name
    assert is_node_only_parameter('qos_overrides./hub/force_spectrum.publisher.depth')
    assert not any(is_node_only_parameter(s.name) for s in PARAMETER_SPECS)


def test_tyre_name_is_described_as_a_string(capsys):
    spec = spec_by_name('tyre_name')
    assert spec.range_text() == 'a string of at most 256 characters'
    rc, out, _ = in_process(['params'], capsys)
    line = next(line for line in out.splitlines() if line.startswith('tyre_name = '))
    assert 'a string' in line and 'number' not in line, line
    row = next(r for r in (REPO / 'docs' / 'parameters.md').read_text().splitlines() if r.startswith('| `tyre_name`'))
    assert 'a string' in row and 'finite number' not in row, row
    with pytest.raises(ParameterError, match='a string of 300 characters is not allowed'):
        default_tyre().replace(tyre_name='x' * 300)


def test_help_texts_print_percent_signs_once(capsys):
    from tyre_wave_ros.cli.main import build_parser

    commands = build_parser()._subparsers._group_actions[0].choices
    seen_percent = False
    for name in commands:
        rc, out, _ = in_process([name, '--help'], capsys)
        assert rc == 0
        assert '%%' not in out, name
        seen_percent |= '%' in out
    assert seen_percent    # make-example-bag's "+15 %" is there, written once


def test_error_lines_never_break_or_grow_without_bound(capsys):
    rc, _, err = in_process(['stiffness', '--quantity', 'a\nb' + 'x' * 100_000, '--frequencies-hz', '1'], capsys)
    assert rc == 2 and len(err.splitlines()) == 1 and len(err) < 3000, len(err)

"""package.xml declares every import of the package with a key rosdep resolves; the colcon section says how."""

from __future__ import annotations

import ast
import importlib.metadata
import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from helpers.paths import REPO

#: Import name -> rosdep key (ROS packages are their own key; Python libraries use rosdistro's python.yaml keys,
#: ``-pip`` where rosdistro installs it with pip). Each key resolves with the README's ``rosdep install`` on
#: Jazzy/noble: checked with rosdep against a rosdistro snapshot (python3-rosbags-pip, python3-numpy, ...: python.yaml;
#: the ROS names: jazzy/distribution.yaml), which the suite does not have.
ROSDEP_KEYS = {
    'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'yaml': 'python3-yaml', 'matplotlib': 'python3-matplotlib',
    'rclpy': 'rclpy', 'rcl_interfaces': 'rcl_interfaces', 'diagnostic_msgs': 'diagnostic_msgs',
    'service_msgs': 'service_msgs', 'rosgraph_msgs': 'rosgraph_msgs', 'lifecycle_msgs': 'lifecycle_msgs',
    'std_msgs': 'std_msgs', 'builtin_interfaces': 'builtin_interfaces', 'tyre_wave_interfaces': 'tyre_wave_interfaces',
    'launch': 'launch', 'rosbags': 'python3-rosbags-pip',
    'launch_ros': 'launch_ros', 'ament_index_python': 'ament_index_python',
}
#: Test dependencies (python.yaml keys).
TEST_KEYS = {'python3-pytest', 'python3-hypothesis'}
#: Imports for which rosdistro has no rosdep key at all, not even a -pip one (python.yaml has no dask, distributed
#: or threadpoolctl entry): optional, so package.xml cannot declare them; the README installs them with pip.
OPTIONAL_WITHOUT_KEY = {'dask', 'distributed', 'threadpoolctl'}


def _imports() -> set[str]:
    names = set()
    for path in [*(REPO / 'tyre_wave_ros').rglob('*.py'), *(REPO / 'launch').glob('*.py')]:
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                names |= {a.name.split('.')[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split('.')[0])
    return names - set(sys.stdlib_module_names) - {'tyre_wave_ros'}


def _declared(path: Path = REPO / 'package.xml') -> set[str]:
    return {e.text for e in ET.parse(path).getroot() if e.tag.endswith('depend')}


def test_every_import_is_declared_in_package_xml_with_a_rosdep_key():
    declared = _declared()
    imports = _imports()
    assert imports - set(ROSDEP_KEYS) - OPTIONAL_WITHOUT_KEY == set(), 'an import with no known key'
    missing = {ROSDEP_KEYS[name] for name in imports - OPTIONAL_WITHOUT_KEY} - declared
    assert not missing, f'package.xml does not declare {sorted(missing)}'
    # Nothing else: a key rosdep cannot resolve (e.g. python3-dask) fails the README's rosdep install as a whole.
    assert declared - set(ROSDEP_KEYS.values()) - TEST_KEYS == set()
    assert OPTIONAL_WITHOUT_KEY <= imports


def test_optional_imports_are_said_so_with_their_pip_pins():
    text = (REPO / 'package.xml').read_text()
    readme = (REPO / 'README.md').read_text()
    section = readme.split('## On a normal ROS 2 Jazzy install (colcon)', 1)[1].split('\n## ', 1)[0]
    pins = dict(re.findall(r'^([A-Za-z0-9_.-]+)(?:\[[^\]]*\])?==(\S+)', (REPO / 'requirements.txt').read_text(),
                           flags=re.M))
    [pip_line] = re.findall(r'^python3 -m pip install .+$', section, flags=re.M)
    for name in sorted(OPTIONAL_WITHOUT_KEY):
        assert name in text.split('<test_depend>')[0], name                 # package.xml says why it is absent
        assert f' {name}=={pins[name]}' in pip_line, (name, pip_line)       # ... and the README how to install it
    assert f' bokeh=={pins["bokeh"]}' in pip_line                            # the Dask dashboard


def _without(modules: str, code: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    """Run ``code`` in a Python in which ``modules`` (comma-separated) cannot be imported."""
    blocker = f'import sys\nfor name in {modules.split(",")!r}:\n    sys.modules[name] = None\n'
    env = {k: v for k, v in os.environ.items() if k != 'PYTHONWARNINGS'}
    return subprocess.run([sys.executable, '-c', blocker + code], capture_output=True, text=True, cwd=cwd, env=env,
                          timeout=300)


def test_without_dask_campaign_and_multistart_fits_say_so_in_one_line(tmp_path):
    from tyre_wave_ros.cli.main import main

    assert main(['make-example-bag', str(tmp_path / 'bags' / 'run1'), '--messages', '3', '--bins', '16']) == 0
    measured = subprocess.run([sys.executable, '-m', 'tyre_wave_ros.cli', 'stiffness', '--config',
                               str(REPO / 'config' / 'front_left.yaml'), '--quantity', 'hub_force_per_displacement',
                               '--log-range', '10', '1000', '8', '--format', 'csv'],
                              capture_output=True, text=True, check=True, timeout=120).stdout
    (tmp_path / 'measured.csv').write_text(measured)
    commands = {
        'campaign': ['campaign', str(tmp_path / 'bags'), '--out', str(tmp_path / 'out'), '--workers', '1'],
        'fit': ['fit', '--config', str(REPO / 'config' / 'default_tyre.yaml'), '--measured',
                'hub_force_per_displacement', str(tmp_path / 'measured.csv'), '--parameter', 'pressure_pa',
                '--starts', '2', '--workers', '1'],
    }
    for name, argv in commands.items():
        result = _without('dask,distributed', f'from tyre_wave_ros.cli.main import main\nsys.exit(main({argv!r}))',
                          tmp_path)
        lines = result.stderr.strip().splitlines()
        assert result.returncode == 2, (name, result.stderr)
        assert len(lines) == 1 and 'Traceback' not in result.stderr, result.stderr
        assert lines[0].startswith(f'tyre-wave {name}: error: this needs dask and distributed, which are not '
                                   'importable here'), lines[0]
        assert 'install them with pip (README, "On a normal ROS 2 Jazzy install")' in lines[0]
    assert not (tmp_path / 'out' / 'campaign.csv').exists()


def test_without_threadpoolctl_the_blas_controller_warns_once_and_the_model_runs(tmp_path):
    code = ('import warnings\n'
            'warnings.simplefilter("always")\n'
            'from tyre_wave_ros.model import surrogate\n'
            'with warnings.catch_warnings(record=True) as seen:\n'
            '    assert surrogate.blas_controller() is None and surrogate.blas_controller() is None\n'
            '    with surrogate.single_blas_thread():\n'
            '        pass\n'
            'print(len(seen)); print(seen[0].message)\n')
    result = _without('threadpoolctl', code, tmp_path)
    assert result.returncode == 0, result.stderr
    count, message = result.stdout.strip().splitlines()
    assert count == '1', result.stdout
    assert message.startswith('threadpoolctl is not installed: surrogate builds and fits use'), message
    assert 'pip install threadpoolctl' in message


def test_readme_colcon_section_names_rosdep_ros2_run_and_the_installed_example():
    text = (REPO / 'README.md').read_text()
    section = text.split('## On a normal ROS 2 Jazzy install (colcon)', 1)[1].split('\n## ', 1)[0]
    assert 'rosdep install --from-paths src -y --ignore-src' in section
    assert 'ros2 run tyre_wave_ros tyre-wave' in section
    assert 'share/tyre_wave_ros/docs/example_displacement_spectrum.csv' in section
    assert "('share/' + package_name + '/docs', ['docs/example_displacement_spectrum.csv'])" in \
        (REPO / 'setup.py').read_text()


def _readme_section(title: str) -> str:
    return (REPO / 'README.md').read_text().split(f'## {title}', 1)[1].split('\n## ', 1)[0]


def test_readme_workspace_layout_lets_rosdep_and_colcon_find_both_packages(tmp_path):
    """The README's clone and link lines, run as written (``~`` a temporary home), give rosdep and colcon both.

    rosdep reads the packages under ``--from-paths src`` with catkin_pkg's ``find_packages`` and colcon with its
    own crawl; neither looks inside a package's folder, where tyre_wave_interfaces is in the repository.
    """
    if not (REPO / '.git').exists():
        pytest.skip('not a git checkout: the README clones it')
    block = re.findall(r'```sh\n(.*?)```', _readme_section('On a normal ROS 2 Jazzy install (colcon)'), flags=re.S)[0]
    lines = block.splitlines()
    assert lines[0] == 'mkdir -p ~/ws/src && git clone "$PWD" ~/ws/src/tyre_wave_ros && cd ~/ws'
    assert lines[1] == 'ln -s tyre_wave_ros/tyre_wave_interfaces src/tyre_wave_interfaces'
    assert 'PIP_BREAK_SYSTEM_PACKAGES=1 rosdep install --from-paths src -y --ignore-src' in lines
    assert 'colcon build' in lines          # no --base-paths: colcon finds both by itself
    env = {**os.environ, 'HOME': str(tmp_path), 'GIT_CONFIG_NOSYSTEM': '1'}
    result = subprocess.run(['bash', '-c', 'set -e\n' + '\n'.join(lines[:2])], cwd=REPO, env=env, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    src = tmp_path / 'ws' / 'src'
    from catkin_pkg.packages import find_packages

    assert sorted(package.name for package in find_packages(str(src)).values()) == ['tyre_wave_interfaces',
                                                                                     'tyre_wave_ros']
    colcon = Path(sys.executable).parent / 'colcon'
    if colcon.exists():
        listed = subprocess.run([str(colcon), 'list', '--names-only'], cwd=tmp_path / 'ws', env=env,
                                capture_output=True, text=True, timeout=120)
        assert listed.returncode == 0, listed.stderr
        assert sorted(listed.stdout.split()) == ['tyre_wave_interfaces', 'tyre_wave_ros']


def test_readme_shell_blocks_hold_only_commands_that_run_as_written():
    """No ``[--option ...]``, ``(a | b)``, ``<placeholder>`` or ``...`` inside an ``sh`` block of the README."""
    blocks = re.findall(r'```sh\n(.*?)```', (REPO / 'README.md').read_text(), flags=re.S)
    assert len(blocks) >= 8
    for block in blocks:
        for line in block.splitlines():
            command = re.split(r'\s#\s', line, maxsplit=1)[0]          # a trailing comment may explain
            assert not re.search(r'\[-', command), line
            assert not re.search(r'\(\S+ ?\| ?\S+\)', command), line
            assert not re.search(r'<[A-Za-z_]+>', command), line
            assert '...' not in command, line


def test_docs_are_current_about_set_up_launch_defaults_order_and_images():
    readme = (REPO / 'README.md').read_text()
    node_md = (REPO / 'docs' / 'node.md').read_text()
    assert 'for the lead to integrate' not in node_md
    # No set-up times in the README (they depend on the machine and its load): neither hoped nor measured ones.
    quick_start = readme[readme.index('## Quick start'):readme.index('## The node')]
    assert not re.search(r'\d\s*(s|min|seconds?|minutes?)\b', quick_start), quick_start
    # The launch defaults as both launch files declare them (tyre_wave_ros.ros.launch_arguments).
    from tyre_wave_ros.ros.launch_arguments import common_arguments

    launch = (REPO / 'launch' / 'four_wheels.launch.py').read_text()
    assert 'checks.common_arguments(WHEELS, config_dir)' in launch
    assert 'checks.common_arguments(WHEELS, config_dir)' in (REPO / 'launch' / 'psd_chain.launch.py').read_text()
    declared = {spec.name: spec.default_value for spec in common_arguments(['front_left'], '/share/config')}
    assert declared['front_left_params'] == '/share/config/front_left.yaml'
    for text in (readme, node_md):
        assert 'config/<wheel>.yaml' in text
        assert 'config/default_tyre.yaml`).' not in text       # the old, wrong launch default
        assert 'last value' in text                              # the -p / --params-file rule
    for argument, default in (('use_sim_time', 'false'), ('log_level', 'info'), ('shutdown_on_error', 'true')):
        assert declared[argument] == default
        assert f'| `{argument}` | `{default}` |' in node_md
    # Each README image says which config it comes from.
    for image, config in (('fig03_vertical_stiffness.png', 'config/paper_table1_sidewall.yaml'),
                          ('fig21_hub_force_components.png', 'config/default_tyre.yaml'),
                          ('validate_third_octave.png', 'config/default_tyre.yaml')):
        before = ''.join(readme.split(f'(docs/images/{image})', 1)[0].rsplit('\n\n', 2)[-2:])
        assert config in before, image


def _package_xml_version(path: Path = REPO / 'package.xml') -> str:
    return ET.parse(path).getroot().findtext('version').strip()


def test_one_version_package_xml_setup_py_and_the_package_agree():
    """package.xml holds the version; setup.py reads it, the installed metadata and __version__ say the same."""
    import tyre_wave_ros

    version = _package_xml_version()
    assert re.fullmatch(r'\d+\.\d+\.\d+', version), version
    assert not re.search(r"version\s*=\s*['\"]", (REPO / 'setup.py').read_text())         # no second copy
    assert "__version__ = '" not in (REPO / 'tyre_wave_ros' / '__init__.py').read_text()
    result = subprocess.run([sys.executable, 'setup.py', '--version'], capture_output=True, text=True, cwd=REPO)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split()[-1] == version
    assert importlib.metadata.version('tyre_wave_ros') == version      # the venv's editable install
    assert tyre_wave_ros.__version__ == version


def test_version_of_a_checkout_that_is_not_installed_comes_from_package_xml(tmp_path):
    """Without the distribution's metadata, __version__ is package.xml's <version> beside the package."""
    (tmp_path / 'tyre_wave_ros').mkdir()
    shutil.copy(REPO / 'tyre_wave_ros' / '__init__.py', tmp_path / 'tyre_wave_ros' / '__init__.py')
    text = (REPO / 'package.xml').read_text()
    (tmp_path / 'package.xml').write_text(text.replace(f'<version>{_package_xml_version()}</version>',
                                                       '<version>9.8.7</version>'))
    # -S: no site-packages, so no installed tyre_wave_ros metadata; the copy in tmp_path is what is imported.
    env = {k: v for k, v in os.environ.items() if k != 'PYTHONPATH'}
    code = 'import sys, tyre_wave_ros; print(tyre_wave_ros.__version__, tyre_wave_ros.__file__, "numpy" in sys.modules)'
    result = subprocess.run([sys.executable, '-S', '-c', code], capture_output=True, text=True, cwd=tmp_path, env=env)
    assert result.returncode == 0, result.stderr
    version, path, numpy_imported = result.stdout.split()
    assert version == '9.8.7' and Path(path).parent.parent == tmp_path and numpy_imported == 'False'

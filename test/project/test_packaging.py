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

from helpers.paths import REPO

#: Import name -> rosdep key (ROS packages are their own key; Python libraries use rosdistro's python.yaml keys).
ROSDEP_KEYS = {
    'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'yaml': 'python3-yaml', 'matplotlib': 'python3-matplotlib',
    'rclpy': 'rclpy', 'rcl_interfaces': 'rcl_interfaces', 'diagnostic_msgs': 'diagnostic_msgs',
    'std_msgs': 'std_msgs', 'builtin_interfaces': 'builtin_interfaces', 'tyre_wave_interfaces': 'tyre_wave_interfaces',
    'launch': 'launch',
    'launch_ros': 'launch_ros', 'ament_index_python': 'ament_index_python',
}
#: Imports without a rosdep key in rosdistro (installed with pip, as the README says).
NO_ROSDEP_KEY = {'rosbags'}
#: Imports declared by their Debian package name, with a comment that no rosdistro key is known (campaign, surrogate).
DEBIAN_NAME_ONLY = {'dask': 'python3-dask', 'distributed': 'python3-distributed',
                    'threadpoolctl': 'python3-threadpoolctl'}   # surrogate builds: one BLAS thread


def _imports() -> set[str]:
    names = set()
    for path in [*(REPO / 'tyre_wave_ros').rglob('*.py'), *(REPO / 'launch').glob('*.py')]:
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                names |= {a.name.split('.')[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split('.')[0])
    return names - set(sys.stdlib_module_names) - {'tyre_wave_ros'}


def test_every_import_is_declared_in_package_xml_with_a_rosdep_key():
    declared = {e.text for e in ET.parse(REPO / 'package.xml').getroot() if e.tag.endswith('depend')}
    imports = _imports()
    assert imports - set(ROSDEP_KEYS) - NO_ROSDEP_KEY - set(DEBIAN_NAME_ONLY) == set(), 'an import with no known key'
    keys = {**ROSDEP_KEYS, **DEBIAN_NAME_ONLY}
    missing = {keys[name] for name in imports - NO_ROSDEP_KEY} - declared
    assert not missing, f'package.xml does not declare {sorted(missing)}'
    text = (REPO / 'package.xml').read_text()
    for name in NO_ROSDEP_KEY & imports:
        assert f'{name} (' in text and 'no rosdep key' in text      # said so in package.xml ...
        assert re.search(rf'pip install [^\n]*\b{name}==', (REPO / 'README.md').read_text())  # ... and how


def test_readme_colcon_section_names_rosdep_ros2_run_and_the_installed_example():
    text = (REPO / 'README.md').read_text()
    section = text.split('## On a normal ROS 2 Jazzy install (colcon)', 1)[1].split('\n## ', 1)[0]
    assert 'rosdep install --from-paths src -y --ignore-src' in section
    assert 'ros2 run tyre_wave_ros tyre-wave' in section
    assert 'share/tyre_wave_ros/docs/example_displacement_spectrum.csv' in section
    assert "('share/' + package_name + '/docs', ['docs/example_displacement_spectrum.csv'])" in \
        (REPO / 'setup.py').read_text()


def test_docs_are_current_about_set_up_launch_defaults_order_and_images():
    readme = (REPO / 'README.md').read_text()
    node_md = (REPO / 'docs' / 'node.md').read_text()
    assert 'for the lead to integrate' not in node_md
    assert '~1 min' not in readme and '96 s' in readme       # measured, not hoped
    # The launch defaults as the launch file has them.
    launch = (REPO / 'launch' / 'four_wheels.launch.py').read_text()
    assert "os.path.join(config_dir, f'{wheel}.yaml')" in launch
    for text in (readme, node_md):
        assert 'config/<wheel>.yaml' in text
        assert 'config/default_tyre.yaml`).' not in text       # the old, wrong launch default
        assert 'last value' in text                              # the -p / --params-file rule
    for argument, default in (('use_sim_time', 'false'), ('log_level', 'info'), ('shutdown_on_error', 'true')):
        assert f"DeclareLaunchArgument('{argument}', default_value='{default}'" in launch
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

"""ament_python set-up of tyre_wave_ros (colcon on a Jazzy install, or pip into a venv)."""

import os
import xml.etree.ElementTree as ET
from glob import glob

from setuptools import find_packages, setup

package_name = 'tyre_wave_ros'


def package_xml_version() -> str:
    """Return ``<version>`` of package.xml beside this file: the one place the version is written (ROS needs it).

    The real path: ``colcon build --symlink-install`` runs a symbolic link to this file in the build directory.
    """
    path = os.path.join(os.path.dirname(os.path.realpath(__file__)), 'package.xml')
    version = (ET.parse(path).getroot().findtext('version') or '').strip()
    if not version:
        raise SystemExit(f'{path}: no <version>')
    return version


setup(
    name=package_name,
    version=package_xml_version(),
    packages=find_packages(exclude=['test', 'test.*', 'bench']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/config/estimator', glob('config/estimator/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.py')),
        ('share/' + package_name + '/docs', ['docs/example_displacement_spectrum.csv']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='tyre_wave_ros maintainers',
    maintainer_email='tyre-wave@example.com',
    description="Pinnington's wave model of a pneumatic tyre as a library and a ROS 2 node.",
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'tyre_wave_node = tyre_wave_ros.ros.node_entry:main',
            'tyre_wave_lifecycle_node = tyre_wave_ros.ros.node_entry:lifecycle_main',
            'spectrum_estimator_node = tyre_wave_ros.ros.estimator_node:main',
            'tyre-wave = tyre_wave_ros.cli.main:main',
        ],
    },
)

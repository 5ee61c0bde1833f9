"""Rewrite the build machine's /opt/python include paths baked into the ROS wheels' CMake files.

The ``ros-*`` message wheels on PyPI export ``*__rosidl_generator_py`` CMake
targets whose ``INTERFACE_INCLUDE_DIRECTORIES`` name
``/opt/python/cp311-cp311/include/python3.11`` and the numpy include folder of
the machine that built them.  CMake stops on non-existent include paths, so
building an interface package against the wheels fails.  This script replaces
those two strings, in ``<venv>/share/*/cmake/*.cmake``, with this interpreter's
include directory and ``numpy.get_include()``.  It is idempotent and must run
again after pip reinstalls any ``ros-*`` message wheel.

Usage: python tools/fix_cmake_paths.py VENV
"""

from __future__ import annotations

import re
import sys
import sysconfig
from pathlib import Path

_PYTHON_INCLUDE = re.compile(r'/opt/python/cp3\d+-cp3\d+/include/python3\.\d+')
_NUMPY_INCLUDE = re.compile(r'/opt/python/cp3\d+-cp3\d+/lib/python3\.\d+/site-packages/numpy/(?:_core|core)/include')


def fix(venv: Path) -> int:
    """Rewrite the paths below ``venv``; return the number of files changed."""
    import numpy

    python_include = sysconfig.get_paths()['include']
    numpy_include = numpy.get_include()
    changed = 0
    for path in sorted((venv / 'share').glob('*/cmake/*.cmake')):
        text = path.read_text(encoding='utf-8')
        new = _NUMPY_INCLUDE.sub(numpy_include, text)
        new = _PYTHON_INCLUDE.sub(python_include, new)
        if new != text:
            path.write_text(new, encoding='utf-8')
            changed += 1
    leftover = [p for p in (venv / 'share').glob('*/cmake/*.cmake') if '/opt/python/' in p.read_text('utf-8')]
    if leftover:
        print('fix_cmake_paths: /opt/python still named in: ' + ', '.join(map(str, leftover[:5])), file=sys.stderr)
        return -1
    return changed


def main() -> int:
    """Command-line entry point."""
    if len(sys.argv) != 2:
        print(__doc__.strip().splitlines()[-1], file=sys.stderr)
        return 2
    changed = fix(Path(sys.argv[1]))
    if changed < 0:
        return 1
    print(f'[setup] fixed /opt/python include paths in {changed} CMake files')
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""tyre_wave_ros: Pinnington's analytical wave model of a pneumatic tyre, as a library and a ROS 2 node.

The subpackages by role: :mod:`.core` (the error base, bounded reading of
input files, the one YAML loader) and :mod:`.process` (heap policy, shutdown
signals) at the bottom; :mod:`.model` (the wave model, pure numpy/scipy) and
:mod:`.signal` (Welch PSDs, amplitude spectra, ISO 8608 roads, band levels)
above them; :mod:`.plotting` (matplotlib figures of model output) and
:mod:`.ros` (the two nodes, their settings, QoS and message conversions); then
:mod:`.bag` (reading, writing, validating and replaying bags), :mod:`.campaign`
(Dask bag campaigns and multi-start fits) and :mod:`.cli` (the ``tyre-wave``
command) on top.  Imports run downwards only: core/process -> model/signal ->
plotting/ros -> bag -> campaign -> cli; a package never imports one above it.
This module imports nothing heavy (no numpy): importing any submodule imports it.
"""

from __future__ import annotations

#: The distribution name (as in ``package.xml`` and ``setup.py``).
_DISTRIBUTION = 'tyre_wave_ros'


def _read_version() -> str:
    """Return the version: the installed distribution's, else ``<version>`` of package.xml beside the checkout.

    ``package.xml`` is the one place the version is written (ROS requires it
    there); ``setup.py`` reads it from there into the distribution's metadata.
    A checkout used without installing falls back to reading the file itself;
    ``0+unknown`` when neither is found.
    """
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(_DISTRIBUTION)
    except PackageNotFoundError:
        pass
    import xml.etree.ElementTree as ET
    from pathlib import Path

    package_xml = Path(__file__).resolve().parent.parent / 'package.xml'
    try:
        text = ET.parse(package_xml).getroot().findtext('version')
    except (OSError, ET.ParseError):
        text = None
    return text.strip() if text and text.strip() else '0+unknown'


def __getattr__(name: str) -> str:
    """Look ``__version__`` up on first use (PEP 562): importlib.metadata is slow to import for every start-up."""
    if name == '__version__':
        value = _read_version()
        globals()['__version__'] = value
        return value
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')

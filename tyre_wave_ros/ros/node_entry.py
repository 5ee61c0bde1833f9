"""Console entry points of ``tyre_wave_node`` and ``tyre_wave_lifecycle_node``: quiet on a signal while loading.

Importing :mod:`tyre_wave_ros.ros.tyre_node` (rclpy, numpy, scipy, the model) takes
a noticeable time; a signal in that time would otherwise end in a
``KeyboardInterrupt`` traceback.  Everything else is
:func:`tyre_wave_ros.ros.tyre_node.main` (or :func:`tyre_wave_ros.ros.lifecycle_node.main`).
"""

from __future__ import annotations

import importlib
import signal


def _run_quietly(module: str) -> int:
    """Import ``module`` with SIGINT/SIGTERM as a quiet exit 0, then return what its ``main`` returns."""
    signalled = []

    def on_signal(number: int, frame: object) -> None:
        signalled.append(number)
        raise KeyboardInterrupt

    for number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(number, on_signal)
    try:
        node_main = importlib.import_module(module, __package__).main
    except BaseException:
        # numpy turns a KeyboardInterrupt inside its C-extension import into an ImportError.
        if signalled:
            return 0
        raise
    return int(node_main())


def main() -> int:
    """Run ``tyre_wave_node``."""
    return _run_quietly('.tyre_node')


def lifecycle_main() -> int:
    """Run ``tyre_wave_lifecycle_node``, the managed variant."""
    return _run_quietly('.lifecycle_node')

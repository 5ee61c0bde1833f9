"""Console entry point of ``tyre_wave_node``: Ctrl-C or SIGTERM while the node's modules load exits quietly.

Importing :mod:`tyre_wave_ros.ros.tyre_node` (rclpy, numpy, scipy, the model) takes
a noticeable time; a signal in that time would otherwise end in a
``KeyboardInterrupt`` traceback.  Everything else is
:func:`tyre_wave_ros.ros.tyre_node.main`.
"""

from __future__ import annotations

import signal


def main() -> int:
    """Import the node module with SIGINT/SIGTERM as a quiet exit 0, then run the node's ``main``."""
    signalled = []

    def on_signal(number: int, frame: object) -> None:
        signalled.append(number)
        raise KeyboardInterrupt

    for number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(number, on_signal)
    try:
        from .tyre_node import main as node_main
    except BaseException:
        # numpy turns a KeyboardInterrupt inside its C-extension import into an ImportError.
        if signalled:
            return 0
        raise
    return node_main()

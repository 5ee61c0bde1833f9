"""Process-level helpers: the heap policy of the executables and their handling of SIGINT and SIGTERM.

:mod:`.allocator` makes glibc's ``malloc`` keep freed memory (the node, the
spectrum estimator and the ``tyre-wave`` CLI call it at start);
:mod:`.shutdown_signals` lets the node executables stop cleanly on the first
signal and ignore a second one, and turns SIGTERM into an exception for the
commands that do not use ROS.  Like :mod:`tyre_wave_ros.core` this is the
bottom layer: it imports the standard library only (no numpy, no ROS, nothing
else of this package), so any package may import it.
"""

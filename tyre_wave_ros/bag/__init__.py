"""Bag tools of ``tyre_wave_ros``: rosbags readers and writers of the spectrum messages.

* :mod:`.typestore`: the rosbags typestore (ROS 2 Jazzy plus this project's ``.msg`` files);
* :mod:`.io`: reading bags (sqlite3 or MCAP), decoding and building messages, atomic writing;
* :mod:`.example`: the synthetic example recording (``tyre-wave make-example-bag``);
* :mod:`.validate` and :mod:`.plots`: ``tyre-wave validate`` (no ROS graph);
* :mod:`.replay`: ``tyre-wave replay`` against the running node (the only module importing rclpy);
* :mod:`.cli`: the subcommands.

Importing this package imports nothing heavy; see docs/bags.md for the user guide.
"""

from .errors import BagError  # noqa: F401

"""Bag tools of ``tyre_wave_ros``: reading, writing and decoding rosbag2 bags of spectra, and the offline tools.

This package holds what works on recorded bags without a ROS graph: the
rosbags typestore and type registration (:mod:`.typestore`), reading
(:mod:`.reader`, with the fast MCAP path :mod:`.mcap_fast` and the CDR codec
:mod:`.cdr`), decoding and building messages (:mod:`.messages`), writing
(:mod:`.writer`, :mod:`.drop_behind`), ``tyre-wave validate``
(:mod:`.validate` orchestrating :mod:`.batch`, :mod:`.prediction`,
:mod:`.pairing`, :mod:`.outputs`, :mod:`.results`, :mod:`.report` and
:mod:`.plots`; :mod:`.validate_psd` for PSDs), ``tyre-wave estimate``
(:mod:`.estimate`), the synthetic example recording (:mod:`.example`) and
``tyre-wave replay`` against the running node (:mod:`.replay`, the only
module that imports rclpy, and only when it runs).  It may import
:mod:`tyre_wave_ros.model`, :mod:`tyre_wave_ros.signal`,
:mod:`tyre_wave_ros.core`, :mod:`tyre_wave_ros.process`, the message
conversions :mod:`tyre_wave_ros.ros.conversions` and
:mod:`tyre_wave_ros.ros.psd_conversions` (nothing else of ``ros/``) and
rosbags; never :mod:`tyre_wave_ros.cli` or :mod:`tyre_wave_ros.campaign`,
and no rclpy at import time.  Importing this package imports nothing heavy;
see docs/bags.md for the user guide.
"""

from .errors import BagError  # noqa: F401

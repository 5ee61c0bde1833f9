"""The ROS 2 side of tyre_wave_ros: both nodes and what they share, params files, message conversions.

``tyre_node`` (``tyre_wave_node``: the tyre model behind a service and
spectrum topics) and ``estimator_node`` (``spectrum_estimator_node``: samples
in, Welch PSD and spectrum out) share their settings schema (``settings``),
QoS (``qos``), counters and diagnostics (``diagnostics``), executors
(``executors``), start-up and shutdown (``startup``); ``tyre_parameters``, ``duplicate_name``,
``evaluation`` and ``surrogate_service`` serve the tyre node; ``params_file``
reads and checks params files and the command line; ``conversions`` and
``psd_conversions`` turn messages into arrays and back (pure numpy, no rclpy at
module level, so the bag code uses them without ROS); ``launch_arguments``
checks the launch files' arguments; ``service_call`` is the client's side of
the service (a request sent again when Fast DDS lost its answer).  This
package may import ``model``, ``signal``, ``core`` and ``process``, rclpy and
the message packages; never ``bag``, ``campaign`` or ``cli``.  Importing it
imports no rclpy.
"""

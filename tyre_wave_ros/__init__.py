"""tyre_wave_ros: Pinnington's analytical wave model of a pneumatic tyre, as a library and a ROS 2 node."""

__version__ = '0.1.0'

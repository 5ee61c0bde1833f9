"""The ``tyre-wave`` command: the entry point, the one list of subcommand modules, one module per group.

:mod:`.main` assembles the parser from :data:`.main.SUBCOMMAND_MODULES` (model,
signal, ROS client, parameters, bags, campaigns) and turns every
:class:`~tyre_wave_ros.core.TyreWaveError` into one line and exit code 2;
:mod:`.arguments` is what the subcommand modules share, :mod:`.ros_session`
the rclpy session of the client subcommands.  The top layer: it may import
every other subpackage, and nothing imports it.  Heavy imports (rclpy, Dask,
rosbags, matplotlib) happen inside the handlers, so ``tyre-wave --help`` and
the model subcommands start without them.
"""

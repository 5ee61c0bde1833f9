"""``python -m tyre_wave_ros.cli``: the same as the ``tyre-wave`` command."""

import sys

from tyre_wave_ros.cli.main import main

sys.exit(main())

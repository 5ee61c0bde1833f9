"""The ROS-free numpy/scipy model of Pinnington's wave model of a tyre.

No module below this package imports ROS.  Importing the package registers
every model quantity with :mod:`tyre_wave_ros.model.quantities`.
"""

from . import (
    sidewall_quantities,  # noqa: F401,E402  (registers the side-wall quantities)
    tyre_quantities,  # noqa: F401,E402  (registers the hub-force and belt quantities)
)
from .parameters import (  # noqa: F401
    NODE_NAME,
    PARAMETER_SPECS,
    BeltParameters,
    CavityParameters,
    ContactParameters,
    CouplingParameters,
    ParameterError,
    ParameterSpec,
    SidewallParameters,
    TyreParameters,
    default_tyre,
    load_tyre_yaml,
)
from .quantities import QuantityError, evaluate  # noqa: F401

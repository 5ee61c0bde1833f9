"""The wave model of a pneumatic tyre (Pinnington 2006): pure numpy/scipy, no ROS.

What it holds: the tyre parameter schema and sets (:mod:`.parameters`,
:mod:`.parameter_specs`), the wave equation of Eq. (2) (:mod:`.wave_equation`),
the side-wall (:mod:`.sidewall`, Section 2), the edge-excited strip and the
width average (:mod:`.strip`, :mod:`.averaging`, Section 3), the belt ring on
its side-wall foundation (:mod:`.belt`, Part 1 as reconstructed), the cavity
(:mod:`.cavity`, Appendix A), the hub force (:mod:`.hubforce`, Section 4), the
damping laws (:mod:`.damping`: the paper's loss factor or a causal one), the
certified surrogate (:mod:`.surrogate`), the time domain (:mod:`.fir`,
:mod:`.time_domain`: the streaming hub-force filter; :mod:`.rational`: the
modes), the named quantities and their
evaluation (:mod:`.quantities`, :mod:`.evaluation`) and the fits to
measurements (:mod:`.fitting`, :mod:`.multistart`).

What it may import: the standard library, numpy, scipy, PyYAML (writing
parameter files), threadpoolctl (the surrogate's BLAS limit) and
:mod:`tyre_wave_ros.core`; never ROS (rclpy, message packages), Dask,
rosbags, matplotlib, nor :mod:`tyre_wave_ros.bag`, :mod:`tyre_wave_ros.signal`
or any package above this one.  Importing :mod:`.quantities` registers every
model quantity.
"""

from .parameters import (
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
from .quantities import QuantityError, evaluate

__all__ = [
    'NODE_NAME',
    'PARAMETER_SPECS',
    'BeltParameters',
    'CavityParameters',
    'ContactParameters',
    'CouplingParameters',
    'ParameterError',
    'ParameterSpec',
    'QuantityError',
    'SidewallParameters',
    'TyreParameters',
    'default_tyre',
    'evaluate',
    'load_tyre_yaml',
]

"""Array types of the model's annotations: numpy arrays by element type.

Inputs that numpy converts (lists, scalars, arrays) are annotated
``numpy.typing.ArrayLike``; arrays the model returns or passes between its
functions are annotated with these aliases.
"""

from __future__ import annotations

from typing import TypeAlias

import numpy as np
from numpy.typing import NDArray

__all__ = ['BoolArray', 'ComplexArray', 'FloatArray', 'IntArray']

#: Real values (frequencies, moduli of complex values, lengths).
FloatArray: TypeAlias = NDArray[np.float64]
#: Complex values (stiffnesses, wavenumbers, amplitudes).
ComplexArray: TypeAlias = NDArray[np.complex128]
#: Masks.
BoolArray: TypeAlias = NDArray[np.bool_]
#: Indices.
IntArray: TypeAlias = NDArray[np.intp]

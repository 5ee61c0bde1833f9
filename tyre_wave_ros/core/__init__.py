"""The bottom layer: the error base, bounded reading of input files and the one YAML loader.

Every other package may import it; it imports only the standard library and
PyYAML (lazily), nothing else of this package.
"""

from .errors import TyreWaveError

__all__ = ['TyreWaveError']

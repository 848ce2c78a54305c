"""The cobots of the paper and a few more, as architecture declarations.

``ARCHITECTURES`` maps a name to a declared :class:`~cobotfmi.architecture.Architecture`.
"""

from .jib import JIB
from .scooter import SCOOTER
from .unicycle import UNICYCLE

ARCHITECTURES = {a.name: a for a in (UNICYCLE, JIB, SCOOTER)}


def get_architecture(name):
    """The built-in architecture called ``name`` (case-insensitive)."""
    for key, architecture in ARCHITECTURES.items():
        if key.lower() == str(name).lower():
            return architecture
    from ..core.errors import ArchitectureError
    raise ArchitectureError(f"unknown cobot {name!r}; expected one of {sorted(ARCHITECTURES)}")

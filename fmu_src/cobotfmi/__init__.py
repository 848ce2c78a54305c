"""cobotfmi: cobot path-following control as FMI 2.0 co-simulation components.

Implements Gillespie, Colgate and Peshkin, "A General Framework for Cobot Control"
(IEEE Trans. Robotics and Automation 17(4), 2001): the kinematic framework
(task, joint, coupling and steering spaces), the feedback-linearising
path-following controller, the paper's cobots, and their packaging as FMUs.

The mathematics lives in :mod:`cobotfmi.core` (numpy only); architectures are
declared with :class:`Architecture`; :mod:`cobotfmi.scenarios` holds the paper's
scenarios and :func:`simulate_reference` runs them.
"""

from .architecture import Architecture, Coordinate, Coupling, Parameter, SymbolicCVT, load_architecture
from .core.cvt import TetrahedralCVT, Wheel
from .scenario import Scenario

__version__ = "0.1.0"

__all__ = ["Architecture", "Coordinate", "Coupling", "Parameter", "SymbolicCVT",
           "TetrahedralCVT", "Wheel", "Scenario", "load_architecture", "simulate_reference"]


def simulate_reference(scenario, **options):
    """Run a scenario on the reference simulator (see :mod:`cobotfmi.simulate`)."""
    from .simulate import simulate_reference as run
    return run(scenario, **options)

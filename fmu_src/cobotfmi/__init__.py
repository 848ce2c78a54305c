"""cobotfmi: cobot path-following control as FMI 2.0 co-simulation components.

Implements Gillespie, Colgate and Peshkin, "A General Framework for Cobot Control"
(IEEE Trans. Robotics and Automation 17(4), 2001): the kinematic framework
(task, joint, coupling and steering spaces), the feedback-linearising
path-following controller, the paper's cobots, and their packaging as FMUs.

The mathematics lives in :mod:`cobotfmi.core` (numpy only); architectures are
declared with :class:`Architecture`; :mod:`cobotfmi.scenarios` holds the paper's
scenarios and :func:`simulate_reference` runs them.
"""

import importlib

__version__ = "0.1.0"

__all__ = ["Architecture", "Coordinate", "Coupling", "Parameter", "SymbolicCVT",
           "TetrahedralCVT", "Wheel", "Scenario", "load_architecture", "simulate_reference"]

#: Where each public name lives; imported on first use (PEP 562), so that importing a
#: sub-module such as :mod:`cobotfmi.cli` does not load sympy and numpy.
_LAZY = {"Architecture": ".architecture", "Coordinate": ".architecture", "Coupling": ".architecture",
         "Parameter": ".architecture", "SymbolicCVT": ".architecture",
         "load_architecture": ".architecture", "TetrahedralCVT": ".core.cvt", "Wheel": ".core.cvt",
         "Scenario": ".scenario"}


def __getattr__(name):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))


def simulate_reference(scenario, **options):
    """Run a scenario on the reference simulator (see :mod:`cobotfmi.simulate`)."""
    from .simulate import simulate_reference as run
    return run(scenario, **options)

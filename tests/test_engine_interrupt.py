"""A Ctrl-C while the engine loads the FMUs is acted on before the next FMU is loaded.

``Engine.run`` defers SIGINT for its whole run (a pythonfmu FMU runs Python inside
``fmi2Instantiate``, where a KeyboardInterrupt would become an FMI status), and the
engine used to look at the deferred signal only once every FMU was loaded and
initialised: seconds after the Ctrl-C. The signal here is real (``os.kill`` of this
process under the engine's own handler) and arrives while the first FMU loads.
"""

import os
import signal

import pytest

from cobotfmi import interrupt
from cobotfmi.cosim import Engine, scenario_system
from cobotfmi.cosim.instance import Instance
from cobotfmi.scenarios import SCENARIOS


def test_sigint_while_loading_stops_before_the_next_fmu(models, monkeypatch):
    loaded = []
    load = Instance.load

    def load_then_sigint(self, *args, **kwargs):
        load(self, *args, **kwargs)
        loaded.append(self.name)
        if len(loaded) == 1:
            os.kill(os.getpid(), signal.SIGINT)  # recorded by the engine's handler

    monkeypatch.setattr(Instance, "load", load_then_sigint)
    engine = Engine(scenario_system(SCENARIOS["jib-line"], models_dir=models), quiet=True)
    assert len(engine.instances) == 3
    with pytest.raises(interrupt.Interrupted, match="interrupted by SIGINT at t = 0 s"):
        engine.run()
    assert len(loaded) == 1, f"loaded {loaded} after the signal"
    assert interrupt.requested() is None

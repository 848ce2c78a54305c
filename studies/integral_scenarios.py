"""The paper's robustness scenarios with the outer loop with integral action.

``jib-line-integral`` and ``scooter-helix-integral`` are ``jib-line`` and
``scooter-helix`` as they are (the same start, path and operator) with
``outer_loop = "integral"`` and the default triple pole at -2 per unit path length
(docs/integral.md), for running both loops side by side in ``robustness.toml``.
"""

import dataclasses

from cobotfmi.core.controller import DEFAULT_POLES
from cobotfmi.scenarios import SCENARIOS as BUILT_IN

SCENARIOS = {
    f"{name}-integral": dataclasses.replace(BUILT_IN[name], name=f"{name}-integral",
                                            outer_loop="integral",
                                            poles=DEFAULT_POLES["integral"])
    for name in ("jib-line", "scooter-helix")
}

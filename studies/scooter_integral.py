"""``scooter-helix-integral``: the built-in ``scooter-helix`` as it is (start, path, operator) with the
outer loop with integral action and its default triple pole at -2 per unit path length
(docs/integral.md), for running both loops side by side in ``robustness.toml``."""

import dataclasses

from cobotfmi.cobots import SCOOTER as ARCHITECTURE
from cobotfmi.core.controller import DEFAULT_POLES
from cobotfmi.scenarios import SCENARIOS as BUILT_IN

SCENARIOS = {"scooter-helix-integral": dataclasses.replace(
    BUILT_IN["scooter-helix"], name="scooter-helix-integral", outer_loop="integral",
    poles=DEFAULT_POLES["integral"])}

"""``jib-line-integral``: the built-in ``jib-line`` as it is (start, path, operator) with the
outer loop with integral action and its default triple pole at -2 per unit path length
(docs/integral.md), for running both loops side by side in ``robustness.toml``."""

import dataclasses

from cobotfmi.cobots import JIB as ARCHITECTURE
from cobotfmi.core.controller import DEFAULT_POLES
from cobotfmi.scenarios import SCENARIOS as BUILT_IN

SCENARIOS = {"jib-line-integral": dataclasses.replace(
    BUILT_IN["jib-line"], name="jib-line-integral", outer_loop="integral",
    poles=DEFAULT_POLES["integral"])}

"""Simulated Seaglider dives with an ADCP, and their ground truth (numpy/scipy only).

`simulate_dive(load_scenario("paper_like"), seed=1)` returns a `SimulatedDive` whose
`.record` is a `DiveRecord` (every input of docs/topics.md) and `.truth` a `DiveTruth`
(track, OTG/TTW velocities, u_o(z, t), descent/ascent profiles, the ADCP noise drawn).
"""

from .current_field import CurrentField
from .ground_truth import TRUTH_ARRAYS, DiveTruth
from .scenario import SCENARIO_NAMES, DiveScenario, load_scenario
from .simulator import SimulatedDive, iter_mission, simulate_dive, simulate_mission

__all__ = ["CurrentField", "DiveScenario", "DiveTruth", "SCENARIO_NAMES", "SimulatedDive",
           "TRUTH_ARRAYS", "iter_mission", "load_scenario", "simulate_dive",
           "simulate_mission"]

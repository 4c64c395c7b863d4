"""formation: design and tune swarm formation controllers that fly around obstacles.

The public API::

    import formation
    scenario = formation.load_scenario("paper")          # a file or a bundled name
    result = formation.simulate(scenario, design=[[20, 30, 50, 20, 30, 50]])
    result.settling_time, result.feasible, result.min_agent_distance
"""

from .api import SimulationResult, simulate
from .errors import DesignError, FormationError, PluginError, ScenarioError
from .scenario import Scenario, bundled_names, load_scenario

__all__ = ["load_scenario", "simulate", "Scenario", "SimulationResult", "bundled_names",
           "FormationError", "ScenarioError", "PluginError", "DesignError"]
__version__ = "0.1.0"

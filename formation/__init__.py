"""formation: design and tune swarm formation controllers that fly around obstacles.

The public API::

    import formation
    scenario = formation.load_scenario("paper")          # a file or a bundled name
    result = formation.simulate(scenario, design=[[20, 30, 50, 20, 30, 50]])
    result.settling_time, result.feasible, result.min_agent_distance
    robust = formation.evaluate(scenario, [24.08, 0.0021, 66.29, 16.83, 22.04, 50.8],
                                draws=256, seed=99)    # over the uncertainty section's draws
    robust.summary()                                    # mean, p95, worst, CVaR, failure rate

Names are imported on first use, so ``import formation`` (and ``formation
--help``) stays fast.
"""

from importlib import import_module

__version__ = "0.1.0"

_EXPORTS = {
    "load_scenario": "formation.scenario.loading",
    "bundled_names": "formation.scenario.loading",
    "Scenario": "formation.scenario.loading",
    "simulate": "formation.api",
    "SimulationResult": "formation.api",
    "evaluate": "formation.robust.evaluation",
    "RobustResult": "formation.robust.evaluation",
    "RobustSpec": "formation.scenario.robust_spec",
    "Statistic": "formation.scenario.robust_spec",
    "parse_statistic": "formation.scenario.robust_spec",
    "make_executor": "formation.execution.executors",
    "optimize": "formation.studies.optimize",
    "compare": "formation.studies.compare",
    "CompareResult": "formation.studies.results",
    "ParetoResult": "formation.studies.results",
    "open_run": "formation.runs.reader",
    "pareto": "formation.studies.pareto.study",
    "analyze": "formation.studies.stability",
    "StudyReport": "formation.studies.optimize",
    "RunRecord": "formation.runs.reader",
    "FormationError": "formation.errors",
    "ScenarioError": "formation.errors",
    "PluginError": "formation.errors",
    "DesignError": "formation.errors",
    "FormationTypeError": "formation.errors",
    "OutputError": "formation.errors",
    "RunFileError": "formation.errors",
    "PluginFailure": "formation.errors",
    "StudyInterrupted": "formation.errors",
    "AnimationError": "formation.errors",
    "DesignTypeError": "formation.errors",
    "MetricNameError": "formation.errors",
    "RobustError": "formation.errors",
    "ExtremesError": "formation.errors",
    "ParetoError": "formation.errors",
    "RefinementError": "formation.errors",
    "ReportError": "formation.errors",
    "RunError": "formation.errors",
    "StudyError": "formation.errors",
    "AnalysisError": "formation.errors",
    "ExecutorError": "formation.errors",
    "ExecutorLost": "formation.errors",
    "ClusterFailure": "formation.errors",
    "BudgetExhausted": "formation.errors",
    "NoKernel": "formation.errors",
    "FlightError": "formation.errors",
}
__all__ = list(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        value = getattr(import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'formation' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + __all__)

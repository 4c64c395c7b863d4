# Defaults of the scenario format that name plug-ins, read by formation.scenario.loading: the core
# names no built-in plug-in, this data does. A file whose name starts with "_" is not a
# bundled scenario (formation.bundled_names() leaves it out).

# The metrics a scenario without a `metrics:` section measures, in this order (their
# result names are the columns of every result, in this order).
metrics: [min-agent-distance, min-obstacle-clearance, saturated-steps, peak-speed,
          final-leader-distance, control-effort]

# Result name -> metric kind: measured whatever a scenario's `metrics:` section lists (added
# after its metrics when missing): every result reports them (SimulationResult's
# min_agent_distance and min_obstacle_distance), and the built-in checks' margins read them.
required:
  min_agent_distance: min-agent-distance
  min_obstacle_distance: min-obstacle-clearance

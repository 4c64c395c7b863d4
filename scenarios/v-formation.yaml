# Beyond the paper: five UAVs in a V follow a waypoint leader round a bend,
# through two circular obstacles that lie across its path.
#
# The paper's leader-ring-spring pulls every agent onto one ring round the
# leader, so it cannot hold a V; leader-offset-spring gives each agent its own
# slot. The slots turn with the leader's heading (frame: heading), so the V
# keeps opening backwards after the bend.
name: v-formation
description: Five UAVs in a V follow a waypoint leader round a bend through two 10 m circular obstacles (speed limit, hysteresis switch, hold-band settling).

time:
  dt: 0.1
  horizon: 600.0
  order: standard

agents:
  count: 5
  dim: 2
  initial:
    frame: leader                  # offsets from the leader at t = 0, which flies along +x
    # the V: apex on the leader, arms 4 m and 8 m behind it, 4 m and 8 m to each side
    positions: [[0.0, 0.0], [-4.0, 4.0], [-4.0, -4.0], [-8.0, 8.0], [-8.0, -8.0]]
    velocity_noise:
      scale: 0.1
      # numpy.random.default_rng(0).standard_normal(10), rounded; breaks the V's mirror symmetry
      values: [0.12573, -0.132105, 0.640423, 0.1049, -0.535669, 0.361595, 1.304, 0.947081,
               -0.703735, -1.265421]

dynamics: {kind: double-integrator, integrator: zoh}
# 5 m/s along +x for 170 m, then 45 degrees to the left; on past the last waypoint.
leader:
  kind: waypoints
  waypoints: [[-100.0, 0.0], [70.0, 0.0], [210.0, 140.0]]
  speed: 5.0
  after_end: continue
# Both obstacles straddle the leader's path, their centres 2 m to its left:
# the leader flies through them and the V must break up to get round.
obstacles:
  - {kind: circle, center: [0.0, 2.0], radius: 10.0}
  - {kind: circle, center: [111.0, 43.8], radius: 10.0}

controller:
  terms:
    inter_agent_repulsion: {kind: inverse-distance-repulsion}
    inter_agent_velocity: {kind: velocity-consensus}
    slot_spring:
      kind: leader-offset-spring
      frame: heading               # x along the leader's velocity, y to its left
      offsets: [[0.0, 0.0], [-4.0, 4.0], [-4.0, -4.0], [-8.0, 8.0], [-8.0, -8.0]]
    leader_velocity: {kind: leader-velocity-match}
    obstacle: {kind: obstacle-power-repulsion, reach: 15.0, power: 4.0}
  schedule: {kind: hysteresis-distance-switch, hysteresis: 10.0}
  gains:
    cruise:
      inter_agent_repulsion: 0.5   # m^2/s^2
      inter_agent_velocity: 0.1    # 1/s
      slot_spring: 0.5             # 1/s^2
      leader_velocity: 1.0         # 1/s
      obstacle: 0.0                # m/s^2
    avoidance: {}                  # every avoidance gain is set by the design vector below

limits: {kind: norm-clip, max_acceleration: 2.0, max_speed: 10.0}
checks:
  - {kind: agent-separation, min_distance: 2.0}
  - {kind: obstacle-clearance, min_clearance: 1.5}
  - {kind: finite-state}
# As paper-sensible.yaml: the paper's 0.05 m/s band, held for 5 s (longer
# than the half period pi / sqrt(0.5) = 4.4 s of an agent swinging about its
# slot at the cruise stiffness, so a turning point of the swing does not
# count as settled). The clock starts when the leader has passed the second
# obstacle's centre (t = 46.0 s): the leader's path is a function of time
# alone, so no design variable moves it, whereas a clock started at the gain
# switch would start wherever d_sw puts it.
settling: {kind: hold-band-settling, tolerance: 0.05, hold: 5.0, trigger: obstacle-passed}
# The default metrics, and the closest agent pair from the leader's first
# coming within 15 m of an obstacle's centre (the obstacle term's reach) to
# the end of the run: the V's own spacing is set at the start, so the
# run-long closest pair need not see the break-up round the obstacles.
metrics:
  - {kind: min-agent-distance}
  - {kind: avoidance-agent-distance, opens_within: 15.0}
  - {kind: min-obstacle-clearance}
  - {kind: saturated-steps}
  - {kind: peak-speed}
  - {kind: final-leader-distance}
  - {kind: control-effort}

# The avoidance gains and the switch distance, in their own units (scale 1):
# k_rep m^2/s^2, k_cons 1/s, k_slot 1/s^2, k_vel 1/s, k_obs m/s^2, d_sw m.
# The upper bounds keep the held-input loop stable at dt = 0.1 s: the
# velocity terms damp an agent's relative velocity at k_vel + 5 k_cons <= 10
# 1/s, below the 2 / dt = 20 1/s at which a held command overshoots and the
# run chatters at the acceleration limit instead of settling. The switch
# distance spans 1.5 to 6 obstacle radii.
#
# The initial point was tuned by simulation (a random search over this box,
# then a round point with margins): it is feasible and settles 21.9 s after
# the passage (56.8 s after its gain switch, --set settling.trigger=gain-switch;
# closest agent pair 3.14 m, also over the avoidance window, closest approach
# to an obstacle surface 3.23 m, peak speed 9.97 m/s); avoidance from
# t = 11.1 s to 57.0 s. All of 200 designs drawn within +-10 % of it (seed 0)
# are feasible and settle (21.4-23.3 s after the passage; 55.5-59.1 s after
# their switch), and so does it under 20 other velocity-noise draws (21.9 s
# each: the noise has died out before the switch). About one design in
# eleven drawn uniformly from the box is feasible (91 of 1024, seed 0).
design:
  - {name: k_rep,  sets: controller.gains.avoidance.inter_agent_repulsion, lower: 0,  upper: 10, initial: 9.0}
  - {name: k_cons, sets: controller.gains.avoidance.inter_agent_velocity,  lower: 0,  upper: 1,  initial: 0.1}
  - {name: k_slot, sets: controller.gains.avoidance.slot_spring,           lower: 0,  upper: 2,  initial: 1.2}
  - {name: k_vel,  sets: controller.gains.avoidance.leader_velocity,       lower: 0,  upper: 5,  initial: 1.5}
  - {name: k_obs,  sets: controller.gains.avoidance.obstacle,              lower: 0,  upper: 20, initial: 16.0}
  - {name: d_sw,   sets: controller.schedule.switch_distance,              lower: 15, upper: 60, initial: 45.0}

# Conditions that vary from flight to flight, for robust studies (formation evaluate,
# --robust): the initial-velocity noise, the first obstacle's size and the second one's
# position (a map error of about 2 m). Draws that change the geometry get a model each.
uncertainty:
  draws: 32
  seed: 1
  vary:
    - {path: agents.initial.velocity_noise.values, distribution: normal, mean: 0.0, std: 1.0}
    - {path: "obstacles[0].radius", distribution: uniform, low: 9.0, high: 11.0}
    - {path: "obstacles[1].center", distribution: normal, std: 2.0}

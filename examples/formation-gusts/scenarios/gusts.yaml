# The paper's scenario (paper-sensible: speed limit, standard step order,
# hold-band settling) flown through seeded wind gusts, with the formation's
# shape measured as well as its velocities. Needs the formation-gusts
# distribution installed beside the toolkit:
#
#   pip install ./examples/formation-gusts
#   formation simulate examples/formation-gusts/scenarios/gusts.yaml
#
# wind-gusts and procrustes-shape-error are this distribution's plug-ins;
# everything else is built in. It lives here, not in the toolkit's
# scenarios/, because the toolkit's own tests load every bundled scenario
# and must pass without this distribution installed.
name: gusts
description: The paper's four UAVs through a 20 m obstacle in seeded wind gusts, shape error measured.

time:
  dt: 0.1
  horizon: 600.0
  order: standard

agents:
  count: 4
  dim: 2
  initial:
    frame: leader
    positions: [[1.5, 0.0], [-1.5, 0.0], [0.0, 1.5], [0.0, -1.5]]
    velocity_noise:
      scale: 0.1
      # MATLAB's rng(1); randn(8,1), as in the paper
      values: [-0.649013765191241, 1.181166041965532, -0.758453297283692, -1.109613038501522,
               -0.845551240007797, -0.572664866457950, -0.558680764473972, 0.178380225849766]

dynamics: {kind: double-integrator, integrator: zoh}
leader: {kind: constant-velocity, start: [-50.0, -50.0], velocity: [5.0, 5.0]}
obstacles:
  - {kind: circle, center: [0.0, 0.0], radius: 20.0}

controller:
  terms:
    inter_agent_repulsion: {kind: inverse-distance-repulsion}
    inter_agent_velocity: {kind: velocity-consensus}
    leader_spring: {kind: leader-ring-spring, ring_radius: 1.5}
    leader_velocity: {kind: leader-velocity-match}
    obstacle: {kind: obstacle-power-repulsion, reach: 30.0, power: 4.0}
    # the plug-in: no gains (a disturbance is not scheduled), so it has no entry in `gains`
    wind: {kind: wind-gusts, amplitude: 0.05, period_min: 2.0, period_max: 20.0, components: 6,
           correlation: 0.5, seed: 1}
  schedule: {kind: latched-distance-switch}
  gains:
    cruise:
      inter_agent_repulsion: 0.5
      inter_agent_velocity: 0.25
      leader_spring: 0.5
      leader_velocity: 0.25
      obstacle: 0.0
    avoidance: {}

limits: {kind: norm-clip, max_acceleration: 2.0, max_speed: 10.0}
checks:
  - {kind: agent-separation, min_distance: 2.0}
  - {kind: obstacle-clearance, min_clearance: 1.5}
  - {kind: finite-state}
# The gusts keep every velocity moving: the paper's 0.05 m/s band is never reached (nor at
# 0.1 m/s); at 0.2 m/s the fmincon design settles in 33.7 s (35.7 s in calm air at 0.05 m/s).
settling: {kind: hold-band-settling, tolerance: 0.2, hold: 5.0, trigger: gain-switch}
metrics:
  - {kind: min-agent-distance}
  - {kind: min-obstacle-clearance}
  - {kind: peak-speed}
  # the plug-in: the square of the initial positions, measured when the run stops
  - {kind: procrustes-shape-error, shape: [[1.5, 0.0], [-1.5, 0.0], [0.0, 1.5], [0.0, -1.5]]}

# The paper's design vector, started at its fmincon optimum (Table 1).
design:
  - {name: x1, sets: controller.gains.avoidance.inter_agent_repulsion, scale: 1.0,  lower: 0, upper: 100, initial: 24.0777}
  - {name: x2, sets: controller.gains.avoidance.inter_agent_velocity,  scale: 0.1,  lower: 0, upper: 100, initial: 0.0021}
  - {name: x3, sets: controller.gains.avoidance.leader_spring,         scale: 0.01, lower: 0, upper: 100, initial: 66.2946}
  - {name: x4, sets: controller.gains.avoidance.leader_velocity,       scale: 0.1,  lower: 0, upper: 100, initial: 16.8299}
  - {name: x5, sets: controller.gains.avoidance.obstacle,              scale: 1.0,  lower: 0, upper: 100, initial: 22.0434}
  - {name: x6, sets: controller.schedule.switch_distance,              scale: 1.0,  lower: 20, upper: 572.958, initial: 50.8013}

# An optimiser may trade settling time for shape, but not lose it: the formation must end
# within 7 m (RMS) of its 1.5 m square; the fmincon design ends at 6.7 m (its avoidance gains
# stay on and hold the agents on a ring of about 8 m), and no design of a 512-point random
# search of the box both settles and ends within 2 m.
objective:
  metric: settling_time
  constraints:
    - {metric: shape_error, max: 7.0}

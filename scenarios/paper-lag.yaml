# The paper's scenario flown by agents whose achieved acceleration lags the command by a
# first-order actuator lag (issue 26): a multirotor's attitude loop tracks a commanded tilt in
# about 0.1-0.2 s, which the point mass of the paper ignores. The controller, obstacle,
# checks and design are the paper's; `uncertainty` draws the lag's time constant over a range
# that brackets the multirotors formation fly measures (docs/vehicles.md), beside the paper's
# initial-velocity noise. A design made robust here is what README's vehicle table flies.
name: paper-lag
description: The paper's scenario behind a first-order actuator lag (tau drawn over 0.04-0.2 s).

time:
  dt: 0.1
  horizon: 3000.0
  order: paper

agents:
  count: 4
  dim: 2
  initial:
    frame: leader
    positions: [[1.5, 0.0], [-1.5, 0.0], [0.0, 1.5], [0.0, -1.5]]
    velocity_noise:
      scale: 0.1
      # MATLAB's rng(1); randn(8,1), in the order a1x, a1y, a2x, a2y, ...
      values: [-0.649013765191241, 1.181166041965532, -0.758453297283692, -1.109613038501522,
               -0.845551240007797, -0.572664866457950, -0.558680764473972, 0.178380225849766]

dynamics: {kind: first-order-lag, tau: 0.1}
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
  schedule: {kind: latched-distance-switch}
  gains:
    cruise:
      inter_agent_repulsion: 0.5
      inter_agent_velocity: 0.25
      leader_spring: 0.5
      leader_velocity: 0.25
      obstacle: 0.0
    avoidance: {}          # every avoidance gain is set by the design vector below

limits: {kind: norm-clip, max_acceleration: 2.0, max_speed: null}
checks:
  - {kind: agent-separation, min_distance: 2.0}
  - {kind: obstacle-clearance, min_clearance: 1.5}
  - {kind: finite-state}
settling: {kind: paper-settling, tolerance: 0.05}

# fd_step: the paper's fmincon finite-difference steps, h = fd_step * max(|x|, 1).
design:
  - {name: x1, sets: controller.gains.avoidance.inter_agent_repulsion, scale: 1.0,  lower: 0, upper: 100, initial: 20, fd_step: 0.01}
  - {name: x2, sets: controller.gains.avoidance.inter_agent_velocity,  scale: 0.1,  lower: 0, upper: 100, initial: 30, fd_step: 0.1}
  - {name: x3, sets: controller.gains.avoidance.leader_spring,         scale: 0.01, lower: 0, upper: 100, initial: 50, fd_step: 0.1}
  - {name: x4, sets: controller.gains.avoidance.leader_velocity,       scale: 0.1,  lower: 0, upper: 100, initial: 20, fd_step: 0.1}
  - {name: x5, sets: controller.gains.avoidance.obstacle,              scale: 1.0,  lower: 0, upper: 100, initial: 30, fd_step: 0.01}
  - {name: x6, sets: controller.schedule.switch_distance,              scale: 1.0,  lower: 20, upper: 572.958, initial: 50, fd_step: 0.01}

# The paper's design vectors and its published figures, to compare against.
references:
  - label: initial
    design: [20, 30, 50, 20, 30, 50]
    published: {settling_time: 141.9, min_agent_distance: 2.1037}
  - label: fmincon (Table 1)
    design: [24.0777, 0.0021, 66.2946, 16.8299, 22.0434, 50.8013]
    published: {settling_time: 34.0, min_agent_distance: 2.1037}
  - label: ga (Table 2)
    design: [91.9202, 1.5019, 82.4238, 14.4036, 34.2422, 409.6430]
    published: {settling_time: 34.7, min_agent_distance: 2.1104}

# The paper's initial velocities are random: the leader's velocity plus 0.1 * N(0, 1) per
# component (the values above are MATLAB's rng(1) draw). Robust studies (formation evaluate,
# --robust) draw other samples of that same noise; every candidate sees the same draws.
uncertainty:
  draws: 64
  seed: 1
  vary:
    - {path: agents.initial.velocity_noise.values, distribution: normal, mean: 0.0, std: 1.0}
    - {path: dynamics.tau, distribution: uniform, low: 0.04, high: 0.2}

# A small valid scenario: the paper's set-up on a short horizon.
# The bad_*.yaml files beside it each break one thing of this file.
name: base
description: four agents, one circle, short horizon

time:
  dt: 0.1
  horizon: 30.0
  order: paper

agents:
  count: 1000000
  dim: 2
  initial:
    frame: leader
    positions: [[1.5, 0.0], [-1.5, 0.0], [0.0, 1.5], [0.0, -1.5]]

dynamics: {kind: double-integrator, integrator: zoh}
leader: {kind: constant-velocity, start: [-50.0, -50.0], velocity: [5.0, 5.0]}
obstacles:
  - {kind: circle, center: [0.0, 0.0], radius: 20.0}

controller:
  terms:
    repulsion: {kind: inverse-distance-repulsion}
    consensus: {kind: velocity-consensus}
    spring: {kind: leader-ring-spring, ring_radius: 1.5}
    damping: {kind: leader-velocity-match}
    obstacle: {kind: obstacle-power-repulsion, reach: 30.0, power: 4.0}
  schedule: {kind: latched-distance-switch}
  gains:
    cruise:
      repulsion: 0.5
      consensus: 0.25
      spring: 0.5
      damping: 0.25
      obstacle: 0.0
    avoidance:
      repulsion: 24.0
      consensus: 0.0002
      spring: 0.66
      damping: 1.68

limits: {kind: norm-clip, max_acceleration: 2.0}
checks:
  - {kind: agent-separation, min_distance: 2.0}
  - {kind: obstacle-clearance, min_clearance: 1.5}
settling: {kind: paper-settling, tolerance: 0.05}

design:
  - {name: k_obs, sets: controller.gains.avoidance.obstacle, lower: 0, upper: 100, initial: 22}
  - {name: d_react, sets: controller.schedule.switch_distance, lower: 20, upper: 500, initial: 50}

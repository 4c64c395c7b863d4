name: tether
description: The paper's swarm and obstacle, with a tether to the leader tuned by the optimiser.

time: {dt: 0.1, horizon: 300.0, order: standard}

agents:
  count: 4
  dim: 2
  initial:
    frame: leader
    positions: [[1.5, 0.0], [-1.5, 0.0], [0.0, 1.5], [0.0, -1.5]]

dynamics: {kind: double-integrator}
leader: {kind: constant-velocity, start: [-50.0, -50.0], velocity: [5.0, 5.0]}
obstacles:
  - {kind: circle, center: [0.0, 0.0], radius: 20.0}

controller:
  terms:
    repulsion: {kind: inverse-distance-repulsion}
    consensus: {kind: velocity-consensus}
    ring: {kind: leader-ring-spring, ring_radius: 1.5}
    damping: {kind: leader-velocity-match}
    obstacle: {kind: obstacle-power-repulsion, reach: 30.0}
    leash: {kind: tether}                  # the plug-in; `length` is set by the design below
  schedule: {kind: latched-distance-switch, switch_distance: 50.0}
  gains:
    cruise: {repulsion: 0.5, consensus: 0.25, ring: 0.5, damping: 0.25, obstacle: 0.0, leash: 0.0}
    avoidance: {repulsion: 24.0, consensus: 0.0002, ring: 0.66, damping: 1.68, obstacle: 22.0}

limits: {kind: norm-clip, max_acceleration: 2.0, max_speed: 10.0}
checks:
  - {kind: agent-separation, min_distance: 2.0}
  - {kind: obstacle-clearance, min_clearance: 1.5}
settling: {kind: hold-band-settling, tolerance: 0.05, hold: 5.0}

design:
  - {name: k_leash, sets: controller.gains.avoidance.leash, lower: 0.0, upper: 0.5, initial: 0.1}
  - {name: slack, sets: controller.terms.leash.length, lower: 5.0, upper: 40.0, initial: 20.0}

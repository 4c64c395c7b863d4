# Olfati-Saber's flocking algorithm (IEEE TAC 2006, Algorithm 3: alpha lattice,
# beta-agents on the obstacle, gamma navigational feedback to the virtual
# leader) on the paper's scenario, to compare with the paper's controller on
# the same settling metric. Everything but the controller is paper-sensible.yaml:
# the geometry, the initial state, the 10 m/s speed limit, the standard step
# order, the checks, the hold-band settling metric and the other metrics. As
# in the paper, a latched switch changes the gains when the leader comes near
# the obstacle; the design vector holds the avoidance gains (each term has
# two, c1 and c2), the switch distance, the beta range and the lattice spacing.
#
# Produced by running `formation simulate` on this file and on paper-sensible.yaml
# (settling time from the leader's passage [from the gain switch, --set
# settling.trigger=gain-switch] / closest agent pair / over the avoidance
# window / closest approach to the obstacle surface):
#   Olfati-Saber, this file's initial point   47.4 s [ 54.5 s]  2.1213 m  6.29 m  3.01 m
#   paper's controller, fmincon (Table 1)     28.5 s [ 35.7 s]  2.1146 m  9.73 m  6.19 m
#   paper's controller, ga (Table 2)          27.1 s [ 37.2 s]  2.1213 m 16.21 m  9.06 m
#   paper's controller, the paper's initial  130.4 s [137.5 s]  2.1146 m  3.74 m  2.31 m
# The virtual leader flies straight through the obstacle's centre, which
# Olfati-Saber's algorithm does not expect of its gamma-agent: the gamma term
# pulls every agent towards the leader, into the obstacle, and the beta-agents
# hold them off its surface, so the agents slide round it slowly and fall
# behind (the last one about 90 m behind the leader 18 s into the run); held
# to 10 m/s they close the gap at 10 - 7.07 = 2.9 m/s, and settle 47.4 s
# after the leader's passage. A wide lattice (12 m, the bound) puts two
# agents on each side of the obstacle and shortens the detour.
#
# The initial point was tuned with formation optimize (random search, then
# CMA-ES with the constraint min_obstacle_distance >= 3 m and spacing <= 12 m,
# the size of the ring the paper's own avoidance gains spread the agents to),
# then rounded. All of 200 designs drawn within +-10 % of it (uniformly,
# numpy seed 0) are feasible and settle (45.8-70.4 s after the passage).
# Lifting the speed limit (--set limits.max_speed=null) does not help this
# design: 48.3 s (the paper's fmincon design: 26.5 s).
name: olfati-vs-paper
description: Olfati-Saber's flocking (alpha, beta, gamma terms) on the paper's scenario (paper-sensible settings), to compare settling times.

time:
  dt: 0.1
  horizon: 3000.0
  order: standard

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

dynamics: {kind: double-integrator, integrator: zoh}
leader: {kind: constant-velocity, start: [-50.0, -50.0], velocity: [5.0, 5.0]}
obstacles:
  - {kind: circle, center: [0.0, 0.0], radius: 20.0}

controller:
  terms:
    # spacing (alpha) and distance (beta) are set by the design vector below
    lattice: {kind: olfati-saber-alpha, range_ratio: 1.2, epsilon: 0.1, a: 5.0, b: 5.0, bump: 0.2}
    obstacle: {kind: olfati-saber-beta, epsilon: 0.1, bump: 0.9}
    navigation: {kind: olfati-saber-gamma}
  schedule: {kind: latched-distance-switch}
  gains:
    # cruise: a soft lattice, well damped; no obstacle term until the switch
    cruise:
      lattice: {c1: 0.2, c2: 1.0}          # 1/s^2, 1/s
      obstacle: {c1: 0.0, c2: 0.0}         # 1/s^2, 1/s
      navigation: {c1: 0.5, c2: 1.0}       # m/s^2, 1/s
    avoidance: {}                          # every avoidance gain is set by the design vector below

limits: {kind: norm-clip, max_acceleration: 2.0, max_speed: 10.0}
checks:
  - {kind: agent-separation, min_distance: 2.0}
  - {kind: obstacle-clearance, min_clearance: 1.5}
  - {kind: finite-state}
# As paper-sensible.yaml: the clock starts at the leader's passage of the
# obstacle's centre (d_switch would move a clock started at the gain switch),
# and avoidance_agent_distance is the closest agent pair from the leader's
# first coming within 30 m of the centre to the end of the run.
settling: {kind: hold-band-settling, tolerance: 0.05, hold: 5.0, trigger: obstacle-passed}
metrics:
  - {kind: min-agent-distance}
  - {kind: avoidance-agent-distance, opens_within: 30.0}
  - {kind: min-obstacle-clearance}
  - {kind: saturated-steps}
  - {kind: peak-speed}
  - {kind: final-leader-distance}
  - {kind: control-effort}

design:
  - {name: c1_alpha, sets: controller.gains.avoidance.lattice.c1,    lower: 0,   upper: 10,  initial: 3.3}
  - {name: c2_alpha, sets: controller.gains.avoidance.lattice.c2,    lower: 0,   upper: 10,  initial: 5.9}
  - {name: c1_beta,  sets: controller.gains.avoidance.obstacle.c1,   lower: 0,   upper: 100, initial: 39.0}
  - {name: c2_beta,  sets: controller.gains.avoidance.obstacle.c2,   lower: 0,   upper: 10,  initial: 0.4}
  - {name: c1_gamma, sets: controller.gains.avoidance.navigation.c1, lower: 0.2, upper: 10,  initial: 5.9}
  - {name: c2_gamma, sets: controller.gains.avoidance.navigation.c2, lower: 0,   upper: 5,   initial: 1.3}
  - {name: d_switch, sets: controller.schedule.switch_distance,      lower: 20,  upper: 200, initial: 50.0}
  - {name: d_beta,   sets: controller.terms.obstacle.distance,       lower: 2,   upper: 50,  initial: 19.0}
  - {name: spacing,  sets: controller.terms.lattice.spacing,         lower: 2.5, upper: 12,  initial: 12.0}

# The paper's scenario, physically sensible: the same geometry, initial
# conditions and design vector as paper.yaml (the faithful model), with three
# changes:
# - the 10 m/s speed limit the paper's text states is enforced (limits.max_speed);
# - the standard step order: the command u_k is computed from the state at
#   step k and used at once, and checks and metrics judge that same state
#   with the mode that produced u_k (the faithful order coasts the first step
#   with u_0 = 0, and judges the state at step k with the mode already chosen
#   for step k+1);
# - hold-band settling: the formation error must stay in the band for a hold
#   time, so a momentary dip below the tolerance does not count as settled.
#
# Produced by running this file (formation.simulate on the three `references`
# designs below), settling time / closest agent pair / closest approach to the
# obstacle surface / peak speed, with the faithful paper.yaml in brackets:
#   initial           137.5 s  2.1146 m  2.311 m  10.00 m/s  (141.9 s  2.1037 m  2.258 m  19.34 m/s)
#   fmincon (Table 1)  35.7 s  2.1146 m  6.189 m  10.00 m/s  ( 34.0 s  2.1037 m  6.123 m  14.51 m/s)
#   ga (Table 2)       37.2 s  2.1213 m  9.064 m  10.00 m/s  ( 34.7 s  2.1104 m  8.943 m  14.33 m/s)
# All three stay feasible. The speed limit decides the settling times (the
# step order alone moves them by -0.1, -0.3 and +0.6 s): the optimised designs
# fly their avoidance and return at 14-15 m/s in the faithful model; held to
# 10 m/s they close the gap more slowly and settle 1.7-2.5 s later. The
# initial design's 4.4 s gain is not a faster return (at t = 40 s its farthest
# agent is 65 m from the leader, against 30 m unclipped): its settling time is
# set by a slow creep back towards the ring that lasts about 100 s, and the
# velocity error of that creep drops below the band a little earlier from the
# state the clipped manoeuvre leaves. The closest agent pair grows with the
# step order: the faithful order coasts the first step with u_0 = 0, and two
# agents drift 0.01 m closer; for the ga design the minimum is now the
# initial spacing itself, 1.5 * sqrt(2) m. The `references` below keep the
# paper's published numbers, which belong to the faithful model.
name: paper-sensible
description: Four UAVs round a virtual leader through a 20 m circular obstacle (speed limit enforced, standard step order, hold-band settling).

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

limits: {kind: norm-clip, max_acceleration: 2.0, max_speed: 10.0}
checks:
  - {kind: agent-separation, min_distance: 2.0}
  - {kind: obstacle-clearance, min_clearance: 1.5}
  - {kind: finite-state}

# Tolerance 0.05 m/s: the paper's, so the figures stay comparable.
# Hold 5 s: the error is built from velocities only, and an agent swinging
# about its place in the formation has zero relative velocity at each turning
# point, half a period apart. With the leader-spring stiffness k the swing's
# half period is pi / sqrt(k); a 5 s hold spans it for k >= 0.4 1/s^2
# (x3 >= 40), which covers the three reference designs (k = 0.5 to 0.82).
# A longer hold only lengthens every run (a run must go on for the hold after
# it enters the band). Holds of 1 to 20 s gave the same settling times on the
# three references and on 128 random designs: on this scenario the error,
# once in the band, stays there, so the hold is a guard, not a correction.
# Trigger gain-switch: the clock starts when the avoidance gains take over,
# as the paper's does, so the figures measure the same interval.
settling: {kind: hold-band-settling, tolerance: 0.05, hold: 5.0, trigger: gain-switch}

# fd_step: the paper's fmincon finite-difference steps, h = fd_step * max(|x|, 1).
design:
  - {name: x1, sets: controller.gains.avoidance.inter_agent_repulsion, scale: 1.0,  lower: 0, upper: 100, initial: 20, fd_step: 0.01}
  - {name: x2, sets: controller.gains.avoidance.inter_agent_velocity,  scale: 0.1,  lower: 0, upper: 100, initial: 30, fd_step: 0.1}
  - {name: x3, sets: controller.gains.avoidance.leader_spring,         scale: 0.01, lower: 0, upper: 100, initial: 50, fd_step: 0.1}
  - {name: x4, sets: controller.gains.avoidance.leader_velocity,       scale: 0.1,  lower: 0, upper: 100, initial: 20, fd_step: 0.1}
  - {name: x5, sets: controller.gains.avoidance.obstacle,              scale: 1.0,  lower: 0, upper: 100, initial: 30, fd_step: 0.01}
  - {name: x6, sets: controller.schedule.switch_distance,              scale: 1.0,  lower: 20, upper: 572.958, initial: 50, fd_step: 0.01}

# The paper's design vectors and its published figures (computed on the
# faithful model, paper.yaml), to compare against.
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

# The paper's scenario, physically sensible: the same geometry, initial
# conditions and design vector as paper.yaml (the faithful model), with four
# changes:
# - the 10 m/s speed limit the paper's text states is enforced (limits.max_speed);
# - the standard step order: the command u_k is computed from the state at
#   step k and used at once, and checks and metrics judge that same state
#   with the mode that produced u_k (the faithful order coasts the first step
#   with u_0 = 0, and judges the state at step k with the mode already chosen
#   for step k+1);
# - hold-band settling: the formation error must stay in the band for a hold
#   time, so a momentary dip below the tolerance does not count as settled;
# - objectives no design variable moves: the settling clock starts at the
#   leader's passage of the obstacle's centre, not at the gain switch (whose
#   distance is x6), and avoidance_agent_distance gives the closest agent
#   pair from the leader's first coming within 30 m of the centre, not from
#   t = 0 (min_agent_distance is reached in the initial square, t <= 0.2 s).
#
# Produced by running this file (formation simulate on the three `references`
# designs below), settling time from the passage [from the gain switch,
# --set settling.trigger=gain-switch] / closest agent pair / over the
# avoidance window / closest approach to the obstacle surface / peak speed:
#   initial           130.4 s [137.5 s]  2.1146 m   3.742 m  2.311 m  10.00 m/s
#   fmincon (Table 1)  28.5 s [ 35.7 s]  2.1146 m   9.733 m  6.189 m  10.00 m/s
#   ga (Table 2)       27.1 s [ 37.2 s]  2.1213 m  16.212 m  9.064 m  10.00 m/s
# and on the faithful paper.yaml (the paper's rule, from the switch):
#   initial           141.9 s            2.1037 m   3.714 m  2.258 m  19.34 m/s
#   fmincon (Table 1)  34.0 s            2.1037 m   2.973 m  6.123 m  14.51 m/s
#   ga (Table 2)       34.7 s            2.1104 m   6.887 m  8.943 m  14.33 m/s
# (the window there: --set 'metrics=[{kind: avoidance-agent-distance}]').
# All three stay feasible. Counted from the switch, as the paper counts, the
# speed limit decides the settling times (the step order alone moves them by
# -0.1, -0.3 and +0.6 s): the optimised designs fly their avoidance and return
# at 14-15 m/s in the faithful model; held to 10 m/s they close the gap more
# slowly and settle 1.7-2.5 s later. From the passage the ga design is the
# faster one: its x6 = 409.6 m switches at the first step, 2.9 s before
# fmincon's 50.8 m does, and the switch-started clock charges it those 2.9 s.
# The initial design's gain is not a faster return (at t = 40 s its farthest
# agent is 65 m from the leader, against 30 m unclipped): its settling time is
# set by a slow creep back towards the ring that lasts about 100 s, and the
# velocity error of that creep drops below the band a little earlier from the
# state the clipped manoeuvre leaves. The run-long closest agent pair grows
# with the step order: the faithful order coasts the first step with u_0 = 0,
# and two agents drift 0.01 m closer; for the ga design the minimum is now the
# initial spacing itself, 1.5 * sqrt(2) m. Over the avoidance window the speed
# limit matters most: unclipped (up to 14.5 m/s, at t = 21.8 s), two of the
# fmincon agents pass 2.97 m apart as they regroup round the leader at
# t = 26.5 s; held to 10 m/s, they never come closer than the 9.73 m they
# have spread to when the window opens (t = 5.8 s). The `references`
# below keep the paper's published closest pairs (faithful model); its
# settling times are left out, counted from the gain switch as they are.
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
# Trigger obstacle-passed: the clock starts when the leader passes the
# obstacle's centre (t = 10.1 s, the first observed step past it). The
# leader's path is a function of time alone, so no design variable moves this
# start; the paper's clock starts at the gain switch, whose distance x6 the
# optimiser sets itself (--set settling.trigger=gain-switch measures from
# there, as paper.yaml does).
settling: {kind: hold-band-settling, tolerance: 0.05, hold: 5.0, trigger: obstacle-passed}

# The default metrics, and the closest agent pair over the avoidance phase:
# min_agent_distance is reached in the initial 1.5 m square within the first
# 0.2 s for every design, so it never measures the manoeuvre;
# avoidance_agent_distance only counts the steps from the leader's first
# coming within 30 m of the obstacle's centre (the obstacle term's reach) to
# the end of the run, a window no design variable moves either.
metrics:
  - {kind: min-agent-distance}
  - {kind: avoidance-agent-distance, opens_within: 30.0}
  - {kind: min-obstacle-clearance}
  - {kind: saturated-steps}
  - {kind: peak-speed}
  - {kind: final-leader-distance}
  - {kind: control-effort}

# fd_step: the paper's fmincon finite-difference steps, h = fd_step * max(|x|, 1).
design:
  - {name: x1, sets: controller.gains.avoidance.inter_agent_repulsion, scale: 1.0,  lower: 0, upper: 100, initial: 20, fd_step: 0.01}
  - {name: x2, sets: controller.gains.avoidance.inter_agent_velocity,  scale: 0.1,  lower: 0, upper: 100, initial: 30, fd_step: 0.1}
  - {name: x3, sets: controller.gains.avoidance.leader_spring,         scale: 0.01, lower: 0, upper: 100, initial: 50, fd_step: 0.1}
  - {name: x4, sets: controller.gains.avoidance.leader_velocity,       scale: 0.1,  lower: 0, upper: 100, initial: 20, fd_step: 0.1}
  - {name: x5, sets: controller.gains.avoidance.obstacle,              scale: 1.0,  lower: 0, upper: 100, initial: 30, fd_step: 0.01}
  - {name: x6, sets: controller.schedule.switch_distance,              scale: 1.0,  lower: 20, upper: 572.958, initial: 50, fd_step: 0.01}

# The paper's design vectors and its published closest pairs (computed on the
# faithful model, paper.yaml), to compare against.
references:
  - label: initial
    design: [20, 30, 50, 20, 30, 50]
    published: {min_agent_distance: 2.1037}
  - label: fmincon (Table 1)
    design: [24.0777, 0.0021, 66.2946, 16.8299, 22.0434, 50.8013]
    published: {min_agent_distance: 2.1037}
  - label: ga (Table 2)
    design: [91.9202, 1.5019, 82.4238, 14.4036, 34.2422, 409.6430]
    published: {min_agent_distance: 2.1104}

# The paper's initial-velocity noise, 0.1 * N(0, 1) per component, for robust studies
# (formation evaluate, --robust); every candidate sees the same draws.
uncertainty:
  draws: 64
  seed: 1
  vary:
    - {path: agents.initial.velocity_noise.values, distribution: normal, mean: 0.0, std: 1.0}

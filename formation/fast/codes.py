"""Codes shared by the adapters (which write them) and the kernels (which branch on them).

A component is described to the kernels by a kind code and a few numbers;
the scalars of a whole model travel in two arrays, ``fpar`` (float64) and
``ipar`` (int64), at the slots named here.
"""

TERM_INVERSE_DISTANCE, TERM_UNIT_VECTOR, TERM_VELOCITY_CONSENSUS = 0, 1, 2
TERM_RING_SPRING, TERM_VELOCITY_MATCH, TERM_OBSTACLE, TERM_OFFSET_SPRING = 3, 4, 5, 6
SCHED_CONSTANT, SCHED_LATCHED, SCHED_HYSTERESIS = 0, 1, 2
LEADER_CONSTANT, LEADER_WAYPOINTS = 0, 1
DYN_ZOH, DYN_ZOH_DRAG, DYN_RK4 = 0, 1, 2
CHECK_SEPARATION, CHECK_CLEARANCE, CHECK_FINITE = 0, 1, 2
SETTLE_PAPER, SETTLE_HOLD = 0, 1
(METRIC_MIN_AGENT, METRIC_MIN_OBSTACLE, METRIC_SATURATED, METRIC_PEAK_SPEED, METRIC_EFFORT,
 METRIC_FINAL_LEADER) = range(6)
ORDER_PAPER, ORDER_STANDARD = 0, 1

# fpar slots
F_DT, F_DT2_HALF, F_DRAG, F_DECAY, F_PHI1, F_PHI2, F_HALF_DT, F_SIXTH_DT = range(8)
F_MAX_ACC, F_MAX_SPEED, F_LEADER_SPEED, F_HYSTERESIS, F_TOLERANCE, F_HOLD_SLACK = range(8, 14)
F_CAP = 14
N_F = 15
# ipar slots
I_STEPS, I_ORDER, I_DYN, I_HAS_ACC, I_HAS_SPEED, I_LEADER, I_LEADER_STOP = range(7)
I_SCHED, I_SETTLE, I_TRIGGER_SWITCH, I_HAS_CAP, I_POW_LOOP = range(7, 12)
N_I = 12
# columns of the integer output
O_SETTLED, O_REASON, O_STEPS = 0, 1, 2

import numpy as np

import formation.testing
from formation_tether import Tether


def test_tether_conforms():
    formation.testing.check_plugin(Tether)


def test_slack_within_length_taut_beyond():
    ctx = formation.testing.make_context(0, stage="control")
    near = Tether().acceleration(ctx, {"gain": np.ones(3), "length": np.full(3, 100.0)})
    assert np.all(near == 0.0)
    far = Tether().acceleration(ctx, {"gain": np.ones(3), "length": np.zeros(3)})
    assert np.allclose(far, -ctx.leader_offset)

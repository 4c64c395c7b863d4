"""A helper kernel in a module of its own, called by a kernel of tests/raising_kernels.py:
numba's traceback then names this module, not the component's kernel."""

from formation.kernels import kernel


@kernel
def check_gain(gain):
    if gain > 1.0:
        raise ValueError("guard gain above 1")
    return 0.0

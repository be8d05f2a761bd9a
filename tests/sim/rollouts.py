"""A short fixed-action rollout shared by the env tests."""

import numpy as np


def trajectory(reset, step, keys, actions, steps: int = 3):
    """The final state and qpos [steps, B, nq] of `steps` steps of fixed actions from
    reset(keys)."""
    state, qpos = reset(keys), []
    for _ in range(steps):
        state = step(state, actions)
        qpos.append(state.data.qpos)
    return state, np.stack(qpos)

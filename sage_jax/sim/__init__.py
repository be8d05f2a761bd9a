"""Everything that touches MuJoCo: MJCF from blueprints, the env (physics, observations,
success, autoreset), the camera, URDF import."""

import contextlib
import io
import logging

# mujoco-mjx prints a line for each optional warp backend it cannot import (CPU machines have
# none); MJX's JAX implementation, the one used here, needs neither.
with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx  # noqa: F401


def _not_mjx_device_line(record: logging.LogRecord) -> bool:
    """False for MJX's "Using JAX default device" line, logged at every model transfer (a
    run prints its devices once itself)."""
    return not str(record.msg).startswith("Using JAX default device")


logging.getLogger().addFilter(_not_mjx_device_line)

"""Everything that touches MuJoCo: MJCF from blueprints, the env (physics, observations,
success, autoreset), the camera, URDF import."""

import contextlib
import io

# mujoco-mjx prints a line for each optional warp backend it cannot import (CPU machines have
# none); MJX's JAX implementation, the one used here, needs neither.
with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx  # noqa: F401

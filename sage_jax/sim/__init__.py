"""Everything that touches MuJoCo: MJCF generation, the env, the camera, the task registry."""

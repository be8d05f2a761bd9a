"""Everything that touches MuJoCo: MJCF from blueprints, the env (physics, observations,
success, autoreset), the camera, URDF import."""

"""Time `camera.part_point_cloud` on a batch of random 32×32 point maps (what the env does at
every step with the camera: autoreset is a select, so the first-frame cloud is drawn each step).

    python -m benchmarks.point_cloud_sampling --batch 512 --points 256
"""

from __future__ import annotations

import argparse

import jax
import numpy as np

from benchmarks.env_throughput import seconds_per_call
from sage_jax.sim import camera as cam


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=512)
    parser.add_argument("--points", type=int, default=256)
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()
    rng = np.random.RandomState(0)
    seg = rng.choice([cam.PART, cam.FLOOR, cam.CARCASS], size=(args.batch, 32, 32))
    maps = rng.randn(args.batch, 32, 32, 3).astype(np.float32)
    keys = jax.random.split(jax.random.PRNGKey(0), args.batch)
    draw = jax.jit(jax.vmap(lambda k, p, s: cam.part_point_cloud(k, p, s, args.points)))
    seconds, _ = seconds_per_call(draw, keys, maps, seg, repeats=args.repeats)
    print(f"{args.batch} clouds of {args.points} points: {seconds * 1000:.1f} ms per call "
          f"({jax.devices()[0].device_kind})")


if __name__ == "__main__":
    main()

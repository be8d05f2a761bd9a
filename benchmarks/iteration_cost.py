"""What one compiled training iteration of train.py's config costs, without running it: XLA's
buffer assignment (temporaries, arguments, outputs) and its static FLOP count, for the RL
iteration and the SFT warm-up's, on whatever backend JAX has. The FLOP count takes each loop
body once: one rollout step and one minibatch step, not their repeats.

    python -m benchmarks.iteration_cost --batch 1024 --set policy.kind=vla env.camera=true \
        sage.expert=pretrained/concept_expert_h100_32 sage.params=estimated sage.align=true
"""

from __future__ import annotations

import argparse
import json

import jax

from benchmarks import report
from sage_jax.algos import config
from sage_jax.algos.trainer import Trainer
from sage_jax.cache import use_compilation_cache

GIB = 2 ** 30


def compiled_cost(fn, *args) -> dict[str, float]:
    """GiB of temporaries, arguments and outputs, and static GFLOP (loop bodies once), of
    `jit(fn)` compiled for abstract args."""
    compiled = jax.jit(fn).lower(*args).compile()
    stats = compiled.memory_analysis()
    return {"gflop": round(compiled.cost_analysis()["flops"] / 1e9, 3),
            "temp_gib": round(stats.temp_size_in_bytes / GIB, 3),
            "argument_gib": round(stats.argument_size_in_bytes / GIB, 3),
            "output_gib": round(stats.output_size_in_bytes / GIB, 3)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=1024)
    parser.add_argument("--set", nargs="*", default=[], help="more train.py overrides")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    resolved = config.resolved([f"num_envs={args.batch}", *args.set])
    use_compilation_cache(resolved["cache_dir"])
    trainer = Trainer(config.from_mapping(resolved))
    runner = jax.eval_shape(trainer.init, jax.random.PRNGKey(0))
    row = {"batch": args.batch, "overrides": args.set, "device": jax.devices()[0].device_kind,
           "rl": compiled_cost(trainer.iteration, runner)}
    if trainer.sft_iterations:
        row["sft"] = compiled_cost(trainer.sft_iteration, runner)
    print(json.dumps(row), flush=True)
    report.save(row, args.json)


if __name__ == "__main__":
    main()

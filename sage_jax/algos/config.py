"""The training configuration, typed and checked: `TrainConfig` (task, batch, budget, the env,
the algorithm, SAGE's switches, the warm-up, the policy, the tracker and the run's own keys),
built from the Hydra config's plain mapping by `from_mapping` (an unknown key or a bad value is
named) and written back to `config.json` by `to_mapping`."""

from __future__ import annotations

import dataclasses
import itertools
import json
import pathlib
import types
import typing
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

from sage_jax.expert.concept_expert import GUIDANCE, PATHS
from sage_jax.expert.tracker import TrackerConfig
from sage_jax.guidance.rewards import RewardConfig
from sage_jax.policy.state_policy import StatePolicyConfig
from sage_jax.policy.vla import VLAConfig
from sage_jax.sim.env import EnvConfig

CONFIG_DIR = pathlib.Path(__file__).parents[1] / "configs"  # train.py's Hydra config
WARMUPS = ("none", "sft")
STUDENT_ACTIONS = ("sample", "mean")


class ConfigError(ValueError):
    """A config key or value the trainer does not accept."""


@dataclasses.dataclass(frozen=True)
class RLConfig:
    """What PPO and GRPO share: Adam's learning rate (annealed linearly to 0 with
    `anneal_lr`), `epochs` × `minibatches` gradient steps per iteration, the ratio's clip range,
    the entropy bonus, gradient clipping, `min_std`, a floor on the policy's std in rollouts
    and losses (0: no floor), `target_kl`, the approximate KL to the rollout policy at which
    an iteration's gradient steps stop (None: all of them), and `obs_norm_in_rl`, whether RL's
    batches update the observation normaliser (False: it stays as the warm-up left it)."""

    name: ClassVar[str]
    learning_rate: float = 3e-4
    anneal_lr: bool = True
    epochs: int = 4
    minibatches: int = 4
    clip_eps: float = 0.2
    entropy_coef: float = 0.0
    max_grad_norm: float = 0.5
    min_std: float = 0.0
    target_kl: float | None = None
    obs_norm_in_rl: bool = True

    def __post_init__(self):
        if not self.min_std >= 0.0:
            raise ValueError(f"min_std must be >= 0 (0: no floor), got {self.min_std}")
        if self.target_kl is not None and not self.target_kl > 0.0:
            raise ValueError(f"algo.target_kl must be > 0 or null (no limit), got "
                             f"{self.target_kl}")
        if self.epochs < 1 or self.minibatches < 1:
            raise ValueError("epochs and minibatches must be >= 1")


@dataclasses.dataclass(frozen=True)
class PPOConfig(RLConfig):
    """PPO (CleanRL/brax-style defaults): `rollout_steps` per env per iteration, GAE's γ and
    λ, the value loss weight, normalised advantages."""

    name: ClassVar[str] = "ppo"
    rollout_steps: int = 20
    gamma: float = 0.99
    gae_lambda: float = 0.95
    value_coef: float = 0.5
    normalize_advantages: bool = True


@dataclasses.dataclass(frozen=True)
class GRPOConfig(RLConfig):
    """GRPO: one fixed-horizon episode per env per iteration, in groups of `group_size` envs
    on one object; `kl_beta` weighs the KL to the policy RL started from; `eps` guards the
    group's standard deviation; `advantage`: the whole return standardised within its group
    ("group") or its success part so plus its dense part centred over the batch ("split") or
    within its group ("split_group"); `balance_parts`: on a task with several target parts,
    each part's advantages rescaled to the batch's RMS."""

    name: ClassVar[str] = "grpo"
    group_size: int = 8
    kl_beta: float = 0.0
    eps: float = 1e-6
    advantage: str = "group"
    balance_parts: bool = False

    def __post_init__(self):
        super().__post_init__()
        if self.advantage not in GRPO_ADVANTAGES:
            raise ValueError(f"algo.advantage '{self.advantage}' unknown; allowed: "
                             f"{', '.join(GRPO_ADVANTAGES)}")


@dataclasses.dataclass(frozen=True)
class OfflineConfig:
    """What the offline algorithms share (algos/offline.py): `updates` gradient steps in all on
    minibatches of `batch_size` transitions drawn uniformly from the dataset (`data`),
    `updates_per_iteration` of them per iteration, each iteration ending with one closed-loop
    episode of `num_envs` fresh envs acting with the policy's mode (its success is the
    iteration's); Adam's learning rate and gradient clipping. No warm-up (`warmup` and `sft.*`
    are for the online algorithms)."""

    name: ClassVar[str]
    updates: int = 20_000
    updates_per_iteration: int = 1_000
    batch_size: int = 256
    learning_rate: float = 3e-4
    max_grad_norm: float = 10.0

    def __post_init__(self):
        if self.updates < 1 or self.updates_per_iteration < 1 or self.batch_size < 1:
            raise ValueError(f"algo={self.name}: updates, updates_per_iteration and batch_size "
                             f"must be >= 1")


@dataclasses.dataclass(frozen=True)
class OfflineSFTConfig(OfflineConfig):
    """SAGE-SFT: the policy fitted to the dataset's actions by likelihood, −log π(a | o), plus
    λ_k·L_kcs on the predicted translation (`sage.kcs`, `sage.lambda_kcs`; v* recorded with the
    dataset); with `sage.kcs=false`, plain behaviour cloning."""

    name: ClassVar[str] = "sft"
    learning_rate: float = 1e-3


@dataclasses.dataclass(frozen=True)
class CQLConfig(OfflineConfig):
    """SAGE-CQL (Kumar et al. 2020, CQL(H)): twin Q networks (`hidden`) with Polyak-averaged
    targets (`tau`), a SAC tanh-Gaussian actor with its entropy temperature tuned toward
    `target_entropy` (null: −action size), and the conservative penalty `cql_weight` ·
    (log Σ exp Q over `cql_samples` uniform and policy actions − Q(s, a_data)); with `lagrange`
    the weight is scaled by a multiplier tuned to hold that gap at `target_gap`; with
    `calibrated` (Cal-QL, Nakamoto et al. 2023) the penalty pushes the policy actions' Q down no
    further than the data's discounted return-to-go from the same state. The reward is
    r_t of `sage.reward` recomputed from the recorded concept parameters (`mode=sparse`: success
    alone); `sage.kcs` adds λ_k·L_kcs on the actor's mean translation."""

    name: ClassVar[str] = "cql"
    gamma: float = 0.99
    tau: float = 0.005
    hidden: tuple[int, ...] = (256, 256)
    cql_weight: float = 5.0
    cql_samples: int = 10
    lagrange: bool = False
    target_gap: float = 1.0
    calibrated: bool = False
    target_entropy: float | None = None

    def __post_init__(self):
        super().__post_init__()
        if not 0.0 <= self.gamma < 1.0 or not 0.0 < self.tau <= 1.0:
            raise ValueError(f"algo=cql: gamma must be in [0, 1) and tau in (0, 1], got "
                             f"{self.gamma} and {self.tau}")
        if self.cql_weight < 0 or self.cql_samples < 1:
            raise ValueError(f"algo=cql: cql_weight must be >= 0 and cql_samples >= 1, got "
                             f"{self.cql_weight} and {self.cql_samples}")


ALGOS: dict[str, type] = {"ppo": PPOConfig, "grpo": GRPOConfig, "sft": OfflineSFTConfig,
                          "cql": CQLConfig}
OFFLINE_ALGOS = tuple(name for name, cls in ALGOS.items() if issubclass(cls, OfflineConfig))
ONLINE_ALGOS = tuple(name for name in ALGOS if name not in OFFLINE_ALGOS)
GRPO_ADVANTAGES = ("group", "split", "split_group")


def check_groups(num_envs: int, group_size: int, what: str = "num_envs") -> None:
    """Raise unless the envs (`what`: which count they are) split into whole GRPO groups."""
    if group_size < 1:
        raise ValueError(f"grpo group_size must be >= 1, got {group_size}")
    if num_envs % group_size:
        raise ValueError(f"{what} ({num_envs}) must be a multiple of grpo group_size "
                         f"({group_size})")


@dataclasses.dataclass(frozen=True)
class SFTConfig:
    """The DAgger-style warm-up: `iterations` of one episode per env each; β (the expert's
    share of executed actions) decays linearly to 0 over the first `expert_fraction` of them;
    Gaussian `expert_noise` on the expert's executed actions widens the states it visits; the
    student executes a sample of its Gaussian or (`student_action=mean`) its mean; the expert
    drives `expert_envs` (a fraction) of the envs throughout, so its own states stay in every
    iteration's data as DAgger's aggregate dataset keeps them."""

    iterations: int = 30
    epochs: int = 8
    minibatches: int = 16
    learning_rate: float = 1e-3
    max_grad_norm: float = 1.0
    expert_noise: float = 0.1
    expert_fraction: float = 0.5
    student_action: str = "sample"
    expert_envs: float = 0.0

    def __post_init__(self):
        if self.iterations < 0 or self.epochs < 1 or self.minibatches < 1:
            raise ValueError("sft iterations must be >= 0, epochs and minibatches >= 1")
        if not 0.0 < self.expert_fraction <= 1.0:
            raise ValueError(f"sft expert_fraction must be in (0, 1], got {self.expert_fraction}")
        if not 0.0 <= self.expert_envs < 1.0:
            raise ValueError(f"sft expert_envs must be in [0, 1), got {self.expert_envs}")
        if self.student_action not in STUDENT_ACTIONS:
            raise ValueError(f"sft student_action '{self.student_action}' unknown; allowed: "
                             f"{STUDENT_ACTIONS}")


@dataclasses.dataclass(frozen=True)
class SageConfig:
    """SAGE switches: the reward and its weights (`reward`: RewardConfig; `reward.mode=sparse` is
    success only), λ_k·L_kcs (on the held steps; with `kcs_until_goal` only those before the
    episode first reaches its goal), λ_a(t)·L_align (VLA with the camera only), λ_a decaying from
    `lambda_align` to 0 over `align_horizon` of the RL iterations; `expert`, a pre-trained
    structural head (python -m sage_jax.expert.pretrain), turns on the concept expert (structural
    head + Adapter + dynamic head), and `params` says which parameters guide (GUIDANCE; `auto`:
    estimated with an expert, else gt_all) and `path` how the first frame is instantiated
    (expert/concept_expert.py's PATHS: the task's concept, or its concept class's generic part;
    `auto`: the class for a concept held out of pre-training). `fit_steps` > 0 fits the
    expert's instance to the first frame's points (expert/fit.py) once per episode, at its first
    step: there all envs when all start together, else at most `fit_share` of the batch (those
    beyond it keep the head's estimate for that episode); under every `params`, gt_all's guide
    ignoring it, so that a sweep's arms share one program."""

    reward: RewardConfig = RewardConfig()
    kcs: bool = True
    lambda_kcs: float = 0.5
    kcs_until_goal: bool = False
    align: bool = False
    lambda_align: float = 0.5
    align_horizon: float = 1.0
    expert: str | None = None
    params: str = "auto"
    path: str = "auto"
    fit_steps: int = 0
    fit_share: float = 0.125

    def __post_init__(self):
        if self.lambda_kcs < 0 or self.lambda_align < 0:
            raise ValueError(f"sage.lambda_kcs and sage.lambda_align must be in [0, inf), got "
                             f"{self.lambda_kcs} and {self.lambda_align}")
        if not self.align_horizon > 0:
            raise ValueError(f"sage.align_horizon must be in (0, inf), got "
                             f"{self.align_horizon}")
        if self.params not in ("auto",) + GUIDANCE:
            raise ValueError(f"sage.params '{self.params}' unknown; allowed: auto, "
                             f"{', '.join(GUIDANCE)}")
        if self.path not in PATHS:
            raise ValueError(f"sage.path '{self.path}' unknown; allowed: {', '.join(PATHS)}")
        if self.fit_steps < 0 or not 0.0 < self.fit_share <= 1.0:
            raise ValueError("sage.fit_steps must be >= 0 (0: no fit) and sage.fit_share in "
                             f"(0, 1]; got {self.fit_steps} and {self.fit_share}")

    @property
    def guidance(self) -> str:
        """`params` with `auto` resolved."""
        if self.params == "auto":
            return "estimated" if self.expert else "gt_all"
        return self.params


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """How a run is kept, not what it trains: its directory (default runs/<task>-<algo>-<time>),
    `resume` (a run directory to continue from its last checkpoint), `warmup_from` (a run
    directory whose warm-up RL starts from), `policy_from` (a run directory whose newest
    policy this run starts from, on its own task), checkpoints every `checkpoint_every` iterations
    (0: none) keeping the last `keep_checkpoints`, an MCAP rollout log of `rollout_log_envs` envs
    every `rollout_log_every` iterations (0: none), an early stop after `max_iterations` or once
    every member's policy has reached `stop_at_success` (a success rate in (0, 1]), the
    data-parallel `devices` ("auto" or N), the compilation cache, and XLA's deterministic ops."""

    run_dir: str | None = None
    resume: str | None = None
    warmup_from: str | None = None
    policy_from: str | None = None
    checkpoint_every: int = 10
    keep_checkpoints: int = 3
    rollout_log_every: int = 50
    rollout_log_envs: int = 2
    max_iterations: int | None = None
    stop_at_success: float | None = None
    devices: str | int = "auto"
    cache_dir: str | None = ".jax_cache"
    deterministic: bool = False

    def __post_init__(self):
        if self.checkpoint_every < 0 or self.keep_checkpoints < 1:
            raise ValueError("checkpoint_every must be >= 0 (0: never) and keep_checkpoints "
                             ">= 1")
        if self.rollout_log_every < 0 or self.rollout_log_envs < 1:
            raise ValueError("rollout_log_every must be >= 0 (0: never) and rollout_log_envs "
                             ">= 1")
        if self.stop_at_success is not None and not 0 < self.stop_at_success <= 1:
            raise ValueError(f"stop_at_success must be in (0, 1] or null, got "
                             f"{self.stop_at_success}")


# The keys a sweep may vary inside one compiled program (population.py): each is read from the
# runner state's `hyper`, never baked into the program. Section -> field names.
SWEEPABLE: dict[str, tuple[str, ...]] = {
    "reward": ("alpha", "w_prog", "w_afford", "sigma", "rho", "w_p", "w_q", "lambda_shape"),
    "sage": ("lambda_kcs", "lambda_align", "align_horizon", "params"),
    "algo": ("learning_rate", "entropy_coef", "clip_eps", "target_kl"),
}
SWEEP_KEYS = tuple(f"{section}.{name}" for section, names in SWEEPABLE.items() for name in names)
# Swept keys whose values are names, carried in `hyper` as their index among these.
SWEEP_CHOICES: dict[str, tuple[str, ...]] = {"sage.params": GUIDANCE}
SWEEP_GRIDS = ("product", "zip")


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """A population trained side by side in one program: the settings of the swept `values`
    (("reward.sigma", (1.0, 0.1)), ...; SWEEP_KEYS only) × `seeds` seeds (the run's seed,
    seed + 1, ...). `grid`: "product" takes every combination of the lists, "zip" pairs them
    element-wise (setting i takes every list's i-th value; the lists have one length). One
    member and no values: an ordinary run."""

    seeds: int = 1
    values: tuple[tuple[str, tuple[float | str, ...]], ...] = ()
    grid: str = "product"

    def __post_init__(self):
        if self.seeds < 1:
            raise ValueError(f"sweep.seeds must be >= 1, got {self.seeds}")
        if self.grid not in SWEEP_GRIDS:
            raise ValueError(f"sweep.grid '{self.grid}' unknown; allowed: "
                             f"{', '.join(SWEEP_GRIDS)}")
        for key, options in self.values:
            if key not in SWEEP_KEYS:
                raise ValueError(f"sweep.{key} cannot be swept; sweepable: "
                                 f"{', '.join(f'sweep.{k}' for k in SWEEP_KEYS)}")
            if not options:
                raise ValueError(f"sweep.{key} is an empty list")
        if self.grid == "zip" and len({len(options) for _, options in self.values}) > 1:
            lengths = ", ".join(f"sweep.{key}: {len(options)}" for key, options in self.values)
            raise ValueError(f"sweep.grid=zip pairs the swept lists element-wise: they need "
                             f"one length, got {lengths}")
        settings = [tuple(values.items()) for values in self.settings()]
        if len(set(settings)) < len(settings):
            raise ValueError("the sweep's settings repeat: give each swept list distinct values "
                             "(with sweep.grid=zip, distinct tuples)")

    @property
    def active(self) -> bool:
        """Whether this is a sweep (values or more than one seed), not an ordinary run."""
        return bool(self.values) or self.seeds > 1

    @property
    def size(self) -> int:
        """The number of members."""
        return self.seeds * len(self.settings())

    def settings(self) -> list[dict[str, float]]:
        """{key: value} of every setting: the grid in key order (product) or the lists'
        i-th values (zip)."""
        keys = [k for k, _ in self.values]
        lists = [options for _, options in self.values]
        points = zip(*lists, strict=True) if self.grid == "zip" and lists else \
            itertools.product(*lists)
        return [dict(zip(keys, point, strict=True)) for point in points]

    def members(self, seed: int) -> list[tuple[int, dict[str, float]]]:
        """(seed, {key: value}) of every member: the settings in order, seeds innermost."""
        return [(seed + s, values) for values in self.settings() for s in range(self.seeds)]


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Everything one training run needs (typed, frozen; `from_mapping` builds it from the
    Hydra config). `data`: the dataset folders an offline algorithm learns from (their
    transitions joined; docs/datasets.md); `total_steps` budgets the online ones."""

    task: str = "drawer"
    warmup: str = "sft"
    seed: int = 0
    num_envs: int = 64
    total_steps: int = 256_000
    data: tuple[str, ...] = ()
    env: EnvConfig = EnvConfig()
    algo: PPOConfig | GRPOConfig | OfflineSFTConfig | CQLConfig = GRPOConfig()
    sage: SageConfig = SageConfig()
    sft: SFTConfig = SFTConfig()
    policy: StatePolicyConfig = StatePolicyConfig()
    vla: VLAConfig = VLAConfig()
    tracker: TrackerConfig = TrackerConfig()
    run: RunConfig = RunConfig()
    sweep: SweepConfig = SweepConfig()

    def __post_init__(self):
        if self.warmup not in WARMUPS:
            raise ValueError(f"warmup '{self.warmup}' unknown; allowed: {WARMUPS}")
        if self.num_envs < 1 or self.total_steps < 1:
            raise ValueError("num_envs and total_steps must be >= 1")
        if self.num_envs % self.sweep.size:
            raise ValueError(f"num_envs ({self.num_envs}) must be a multiple of the sweep's "
                             f"{self.sweep.size} members (each gets num_envs / members envs)")
        if isinstance(self.algo, GRPOConfig):
            check_groups(self.num_envs // self.sweep.size, self.algo.group_size,
                         "num_envs / sweep members" if self.sweep.active else "num_envs")
        if self.offline:
            self._check_offline()
        elif self.data:
            raise ValueError(f"data= is what the offline algorithms ({', '.join(OFFLINE_ALGOS)}) "
                             f"learn from; algo={self.algo.name} collects its own")
        if self.run.policy_from and (self.run.warmup_from or self.offline):
            raise ValueError("policy_from starts online training from another run's policy; "
                             "it cannot be combined with warmup_from, nor used by algo="
                             f"{self.algo.name}")
        if self.sweep.active and self.run.warmup_from:
            raise ValueError("warmup_from starts one run from another's warm-up; a sweep "
                             "trains its own (leave warmup_from unset)")
        vision = self.policy.kind == "vla" and self.env.camera
        if self.sage.align and not vision:
            raise ValueError("sage.align=true aligns the VLA's image-patch tokens: it needs "
                             "policy.kind=vla and env.camera=true")
        if self.sage.guidance != "gt_all" and not self.sage.expert:
            raise ValueError(f"sage.params={self.sage.guidance} needs the concept expert: "
                             "sage.expert=<dir> (python -m sage_jax.expert.pretrain --out <dir>)")
        if self.sage.expert and not vision:
            raise ValueError("sage.expert (the concept expert) reads the first frame's part "
                             "points and F_VLA: it needs policy.kind=vla and env.camera=true")

    @property
    def offline(self) -> bool:
        """Whether the algorithm learns from `data` rather than from its own rollouts."""
        return isinstance(self.algo, OfflineConfig)

    def _check_offline(self) -> None:
        """What an offline algorithm needs: a dataset, the state policy, no camera-only SAGE
        terms, and a reward recomputable from the recorded concept parameters."""
        name = f"algo={self.algo.name}"
        if not self.data:
            raise ValueError(f"{name} learns from a recorded dataset: give data=<folder> or "
                             f"data=[<folder>,...] (python -m sage_jax.data.record)")
        if self.policy.kind != "state":
            raise ValueError(f"{name} trains the state policy (policy.kind=state); "
                             f"policy.kind={self.policy.kind} is for the online algorithms")
        if self.sage.align or self.sage.expert:
            raise ValueError(f"{name} is guided by the recorded concept parameters: leave "
                             f"sage.align=false and sage.expert=null")
        if self.sage.reward.shaping == "potential":
            raise ValueError(f"{name}: sage.reward.shaping=potential needs Φ of each episode's "
                             f"first state, which a dataset does not record; allowed: none")



def hyper_value(key: str, value: float | str | None) -> float:
    """A swept key's value as `hyper` carries it: a name as its index among SWEEP_CHOICES,
    algo.target_kl's null (no limit) as inf, else the number."""
    if key in SWEEP_CHOICES:
        return float(SWEEP_CHOICES[key].index(value))
    return float("inf") if value is None else float(value)


def hyper_of(cfg: TrainConfig) -> dict[str, float]:
    """The value of every sweepable key (SWEEP_KEYS) the config's algorithm has, as `hyper`
    carries it (`hyper_value`); {key: value}. sage.params only with a concept expert (without
    one the simulator's instance guides)."""
    sections = {"reward": cfg.sage.reward, "sage": cfg.sage, "algo": cfg.algo}
    values = {f"{section}.{name}": getattr(sections[section], name)
              for section, names in SWEEPABLE.items() for name in names
              if hasattr(sections[section], name)}
    if cfg.sage.expert:
        values["sage.params"] = cfg.sage.guidance  # `auto` resolved
    else:
        del values["sage.params"]
    return {k: hyper_value(k, v) for k, v in values.items()}


def with_values(cfg: TrainConfig, values: Mapping[str, float]) -> TrainConfig:
    """`cfg` with sweepable keys ({"reward.sigma": 0.1, ...}) set, each checked."""
    by_section = {section: {k.split(".", 1)[1]: v for k, v in values.items()
                            if k.startswith(section + ".")} for section in SWEEPABLE}
    try:
        reward = dataclasses.replace(cfg.sage.reward, **by_section["reward"])
        sage = dataclasses.replace(cfg.sage, reward=reward, **by_section["sage"])
        algo = dataclasses.replace(cfg.algo, **by_section["algo"])
        return dataclasses.replace(cfg, sage=sage, algo=algo)
    except TypeError:
        missing = [k for k in by_section["algo"] if not hasattr(cfg.algo, k)]
        raise ConfigError(f"sweep: algo={cfg.algo.name} has no {', '.join(missing)} to "
                          f"sweep") from None
    except ValueError as e:
        raise ConfigError(f"sweep: {e}") from e


def member_config(cfg: TrainConfig, member: int) -> TrainConfig:
    """The ordinary run a sweep's member `member` equals: its seed and values, its share of
    the envs, no sweep."""
    seed, values = cfg.sweep.members(cfg.seed)[member]
    single = dataclasses.replace(cfg, seed=seed, num_envs=cfg.num_envs // cfg.sweep.size,
                                 sweep=SweepConfig())
    return with_values(single, values)


def _sweep(values: Mapping, path: str = "sweep") -> SweepConfig:
    """SweepConfig from its mapping: `seeds` and a list (or one value) per swept key, by
    section (unset keys: null)."""
    values = dict(values)
    seeds = values.pop("seeds", 1)
    grid = values.pop("grid", "product")
    unknown = sorted(set(values) - set(SWEEPABLE))
    if unknown:
        raise ConfigError(f"unknown config key(s) {[f'{path}.{k}' for k in unknown]}; allowed "
                          f"under '{path}': {['seeds', 'grid', *SWEEPABLE]}")
    swept = []
    for section, names in SWEEPABLE.items():
        given = dict(values.get(section) or {})
        bad = sorted(set(given) - set(names))
        if bad:
            raise ConfigError(f"{[f'{path}.{section}.{k}' for k in bad]} cannot be swept; "
                              f"sweepable: {', '.join(f'{path}.{k}' for k in SWEEP_KEYS)}")
        for name in names:
            options = given.get(name)
            if options is None:
                continue
            options = options if isinstance(options, (list, tuple)) else [options]
            key = f"{path}.{section}.{name}"
            swept.append((f"{section}.{name}",
                          tuple(_swept_value(f"{section}.{name}", v, key) for v in options)))
    try:
        return SweepConfig(seeds=_value(int, seeds, f"{path}.seeds"), values=tuple(swept),
                           grid=_value(str, grid, f"{path}.grid"))
    except ValueError as e:
        raise ConfigError(str(e)) from e


def _swept_value(name: str, value: Any, key: str) -> float | str:
    """One option of the swept key `name` (config path `key`): a name among SWEEP_CHOICES, or a
    number."""
    if name not in SWEEP_CHOICES:
        return _value(float, value, key)
    if value not in SWEEP_CHOICES[name]:
        raise ConfigError(f"{key}: '{value}' unknown; allowed: "
                          f"{', '.join(SWEEP_CHOICES[name])}")
    return value


def _sweep_mapping(sweep: SweepConfig) -> dict:
    """The mapping `_sweep` reads back."""
    out: dict = {"seeds": sweep.seeds, "grid": sweep.grid}
    for key, options in sweep.values:
        section, name = key.split(".", 1)
        out.setdefault(section, {})[name] = list(options)
    return out


SECTIONS: dict[str, type] = {"env": EnvConfig, "sage": SageConfig, "sft": SFTConfig,
                             "policy": StatePolicyConfig, "vla": VLAConfig,
                             "tracker": TrackerConfig}
TOP_KEYS = ("task", "warmup", "seed", "num_envs", "total_steps", "data")
RUN_KEYS = tuple(f.name for f in dataclasses.fields(RunConfig))


def _value(hint: Any, value: Any, key: str) -> Any:
    """`value` as the annotated type `hint` (None where the hint allows it)."""
    if isinstance(hint, types.UnionType):
        options = typing.get_args(hint)
        if value is None and type(None) in options:
            return None
        plain = tuple(typing.get_origin(t) or t for t in options if t is not type(None))
        if isinstance(value, plain) and not isinstance(value, tuple):
            return value
        hint = next(t for t in options if t is not type(None))
    if typing.get_origin(hint) is tuple and typing.get_args(hint)[0] is str:
        value = [value] if isinstance(value, str) else value
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise ConfigError(f"'{key}' must be a list of paths, got {value!r}")
        return tuple(value)
    if typing.get_origin(hint) is tuple and typing.get_args(hint)[0] is float:
        try:
            return tuple(float(v) for v in value)
        except (TypeError, ValueError) as e:
            raise ConfigError(f"'{key}' must be a list of numbers, got {value!r}") from e
    if typing.get_origin(hint) is tuple:
        try:
            return tuple(_integer(v) for v in value)
        except (TypeError, ValueError, OverflowError) as e:
            raise ConfigError(f"'{key}' must be a list of integers, got {value!r}") from e
    if dataclasses.is_dataclass(hint) and isinstance(value, Mapping):
        return build(hint, value, key)
    if hint is bool and not isinstance(value, bool):
        raise ConfigError(f"'{key}' must be true or false, got {value!r}")
    if hint in (int, float, str):
        try:
            return _integer(value) if hint is int else hint(value)
        except (TypeError, ValueError, OverflowError) as e:
            raise ConfigError(f"'{key}' must be {hint.__name__}, got {value!r}") from e
    return value


def _integer(value: Any) -> int:
    """An int from a config value; ValueError for a float with a fractional part."""
    if isinstance(value, float) and not value.is_integer():
        raise ValueError(f"{value} is not a whole number")
    return int(value)


def build(cls: type, values: Mapping, path: str) -> Any:
    """A frozen config dataclass from a mapping; unknown keys and bad values are named."""
    fields = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - fields)
    if unknown:
        raise ConfigError(f"unknown config key(s) {[f'{path}.{k}' for k in unknown]}; "
                          f"allowed under '{path}': {sorted(fields)}")
    hints = typing.get_type_hints(cls)
    kwargs = {k: _value(hints[k], v, f"{path}.{k}") for k, v in values.items()}
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"bad value under '{path}': {e}") from e


def from_mapping(cfg: Mapping) -> TrainConfig:
    """TrainConfig from the Hydra config as a plain mapping (or a run's config.json): the
    top-level keys, a section per config, `algo` with its `name`, and the run's keys."""
    cfg = dict(cfg)
    cfg.pop("hydra", None)
    cfg.pop("recipe", None)  # a recipe is applied by Hydra before this
    unknown = sorted(set(cfg) - set(TOP_KEYS) - set(SECTIONS) - set(RUN_KEYS)
                     - {"algo", "sweep"})
    if unknown:
        raise ConfigError(f"unknown config key(s) {unknown}; allowed: "
                          f"{sorted((*TOP_KEYS, *SECTIONS, *RUN_KEYS, 'algo', 'sweep'))}")
    algo = dict(cfg.get("algo") or {})
    name = algo.pop("name", TrainConfig.algo.name)
    if name not in ALGOS:
        raise ConfigError(f"algo '{name}' unknown; allowed: {tuple(ALGOS)}")
    top = {k: _value(typing.get_type_hints(TrainConfig)[k], cfg[k], k)
           for k in TOP_KEYS if k in cfg}
    if isinstance((cfg.get("sage") or {}).get("reward"), str):  # a config.json of before
        cfg["sage"] = {**cfg["sage"], "reward": {"mode": cfg["sage"]["reward"]}}
    sections = {key: build(cls, cfg[key] or {}, key) for key, cls in SECTIONS.items()
                if key in cfg}
    run = build(RunConfig, {k: cfg[k] for k in RUN_KEYS if k in cfg}, "run")
    sweep = _sweep(cfg.get("sweep") or {})
    try:
        out = TrainConfig(**top, **sections, algo=build(ALGOS[name], algo, "algo"), run=run,
                          sweep=sweep)
    except ValueError as e:
        raise ConfigError(str(e)) from e
    for _, values in sweep.members(out.seed)[:: sweep.seeds]:  # every value checked, by key
        with_values(out, values)
    return out


def to_mapping(cfg: TrainConfig) -> dict:
    """The plain mapping `from_mapping` reads back, as JSON holds it (config.json)."""
    out = {k: getattr(cfg, k) for k in TOP_KEYS}
    out["algo"] = {"name": cfg.algo.name, **dataclasses.asdict(cfg.algo)}
    out.update({k: dataclasses.asdict(getattr(cfg, k)) for k in SECTIONS})
    out.update(dataclasses.asdict(cfg.run))
    out["sweep"] = _sweep_mapping(cfg.sweep)
    return json.loads(json.dumps(out))  # tuples as lists


def resolved(overrides: Sequence[str] = ()) -> dict:
    """The Hydra config train.py would run with these overrides, as a plain mapping."""
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf import OmegaConf

    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        try:
            cfg = compose(config_name="config", overrides=list(overrides))
        except (HydraException, ValueError, TypeError) as e:  # an override Hydra refuses
            raise ConfigError(str(e).split("\n")[0]) from e
    out = OmegaConf.to_container(cfg, resolve=True)
    out.pop("hydra", None)
    return out


def from_overrides(overrides: Sequence[str] = ()) -> TrainConfig:
    """The TrainConfig train.py would run with these overrides (`key=value` strings)."""
    return from_mapping(resolved(overrides))

"""Actor-critic on privileged low-dimensional state (`obs=state`): normalised observations, an
MLP torso shared by a Gaussian action head (7-D mean, state-independent log-std) and a value
head."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from sage_jax.nn import layers, normalize
from sage_jax.nn.distributions import DiagNormal

STATE_KEYS = ("proprio", "privileged")


POLICY_KINDS = ("state", "vla")


@dataclasses.dataclass(frozen=True)
class StatePolicyConfig:
    """`kind`: this MLP on the state ("state") or the VLA stand-in ("vla", configured in
    VLAConfig); hidden widths of the torso and the initial action standard deviation."""

    kind: str = "state"
    hidden: tuple[int, ...] = (128, 128)
    init_log_std: float = -0.5
    normalize_obs: bool = True

    def __post_init__(self):
        if self.kind not in POLICY_KINDS:
            raise ValueError(f"policy kind '{self.kind}' unknown; allowed: {POLICY_KINDS}")


def state_features(obs: dict[str, jax.Array]) -> jax.Array:
    """Concatenated state observation; {proprio [..., 14], privileged [..., 11]} -> [..., 25]."""
    return jnp.concatenate([obs[k] for k in STATE_KEYS], axis=-1)


def init(key: jax.Array, obs_dim: int, action_dim: int,
         config: StatePolicyConfig = StatePolicyConfig()) -> dict:
    """Parameters of the torso, the action mean and value heads, and the log-std."""
    kt, ka, kv = jax.random.split(key, 3)
    width = config.hidden[-1]
    params = {
        "torso": layers.mlp_init(kt, (obs_dim, *config.hidden)),
        "action": layers.linear_init(ka, width, action_dim, scale=0.01),
        "value": layers.linear_init(kv, width, 1, scale=1.0),
        "log_std": jnp.full((action_dim,), config.init_log_std, jnp.float32),
    }
    return with_obs_norm(params, obs_dim, config)


def with_obs_norm(params: dict, obs_dim: int, config: StatePolicyConfig) -> dict:
    """Adds empty running statistics of the state [obs_dim] where the config asks for them."""
    return {**params, "obs_norm": normalize.running_stats_init(obs_dim)} if config.normalize_obs \
        else params


def update_obs_norm(params: dict, obs: dict[str, jax.Array]) -> dict:
    """Params with the state statistics updated by a batch of observations [..., D] (no-op
    without statistics)."""
    if "obs_norm" not in params:
        return params
    x = state_features(obs)
    stats = normalize.running_stats_update(params["obs_norm"], x.reshape(-1, x.shape[-1]))
    return {**params, "obs_norm": stats}


def normalized_state(params: dict, obs: dict[str, jax.Array]) -> jax.Array:
    """The state features, normalised where the params hold statistics; [..., D]."""
    x = state_features(obs)
    return normalize.normalize(params["obs_norm"], x) if "obs_norm" in params else x


def apply(params: dict, obs: dict[str, jax.Array]) -> tuple[DiagNormal, jax.Array]:
    """Action distribution [..., A] and value estimate [...] for a state observation."""
    h = jax.nn.tanh(layers.mlp(params["torso"], normalized_state(params, obs), jax.nn.tanh))
    mean = layers.linear(params["action"], h)
    log_std = jnp.broadcast_to(params["log_std"], mean.shape)
    return DiagNormal(mean=mean, log_std=log_std), layers.linear(params["value"], h)[..., 0]

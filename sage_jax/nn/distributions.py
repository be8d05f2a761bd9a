"""The action distribution: a diagonal Gaussian whose samples the env clips to [-1, 1]
("clipped normal"); log-probabilities and entropy are those of the unclipped Gaussian."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from sage_jax.types import PyTreeNode

_LOG_2PI = jnp.log(2.0 * jnp.pi)


class DiagNormal(PyTreeNode):
    """N(mean, diag(exp(log_std))²): mean [..., A], log_std [..., A]."""

    mean: jax.Array
    log_std: jax.Array

    def sample(self, key: jax.Array) -> jax.Array:
        """One reparameterised sample; [..., A]."""
        return self.mean + jnp.exp(self.log_std) * jax.random.normal(key, self.mean.shape)

    def log_prob(self, x: jax.Array) -> jax.Array:
        """log density summed over the action axis; [..., A] -> [...]."""
        z = (x - self.mean) * jnp.exp(-self.log_std)
        return jnp.sum(-0.5 * z * z - self.log_std - 0.5 * _LOG_2PI, axis=-1)

    def entropy(self) -> jax.Array:
        """Differential entropy summed over the action axis; [...]."""
        return jnp.sum(self.log_std + 0.5 * (1.0 + _LOG_2PI), axis=-1)

    def with_min_std(self, min_std: float) -> DiagNormal:
        """The same Gaussian with its std floored at `min_std` (0: unchanged)."""
        if min_std <= 0:
            return self
        return self.replace(log_std=jnp.maximum(self.log_std, jnp.log(min_std)))

    def mode(self) -> jax.Array:
        """The most likely action (the mean); [..., A]."""
        return self.mean

    def kl(self, other: DiagNormal) -> jax.Array:
        """KL(self ‖ other) summed over the action axis; [...]."""
        var_ratio = jnp.exp(2 * (self.log_std - other.log_std))
        diff = (self.mean - other.mean) * jnp.exp(-other.log_std)
        return jnp.sum(0.5 * (var_ratio + diff * diff - 1.0) - (self.log_std - other.log_std),
                       axis=-1)


class TanhNormal(PyTreeNode):
    """a = tanh(u), u ~ N(mean, diag(exp(log_std))²): SAC's squashed Gaussian, its actions
    inside (−1, 1); mean [..., A], log_std [..., A]."""

    mean: jax.Array
    log_std: jax.Array

    def sample_and_log_prob(self, key: jax.Array) -> tuple[jax.Array, jax.Array]:
        """A reparameterised sample [..., A] and its log density [...] (the Gaussian's, less
        Σ log(1 − tanh(u)²), computed as 2·(log 2 − u − softplus(−2u)) for stability)."""
        base = DiagNormal(self.mean, self.log_std)
        u = base.sample(key)
        log_det = jnp.sum(2.0 * (jnp.log(2.0) - u - jax.nn.softplus(-2.0 * u)), axis=-1)
        return jnp.tanh(u), base.log_prob(u) - log_det

    def mode(self) -> jax.Array:
        """tanh of the Gaussian's mean (the action a trained policy executes); [..., A]."""
        return jnp.tanh(self.mean)

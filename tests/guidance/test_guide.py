"""The guide's G_set: kept at P_k = 0 and moved with the part, it is the blueprint's at every
P_k; a blueprint whose set has another size is refused by name."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sage_jax.concepts import library
from sage_jax.concepts.blueprints import KinematicParams
from sage_jax.guidance import guide as G


@pytest.mark.parametrize("concept", ["prismatic_drawer", "revolute_door", "bucket"])
def test_the_guide_s_grasps_move_with_the_part(concept):
    blueprint = library.get(concept)
    p = blueprint.sample(jax.random.PRNGKey(4))
    ps = blueprint.structural_params(p)
    guide = G.true_guide(blueprint, p, ps, ps.joint_range[0])
    for fraction in (0.0, 0.3, 1.0):
        q = ps.joint_range[0] + fraction * (ps.joint_range[1] - ps.joint_range[0])
        ours = G.guided_grasps(guide, q)
        theirs = blueprint.grasp_set(p, ps, KinematicParams(q=q))
        np.testing.assert_allclose(ours.pos, theirs.pos, atol=1e-6)
        np.testing.assert_allclose(np.abs(np.sum(ours.quat * theirs.quat, -1)), 1.0, atol=1e-6)
    # A tracked guide's grasps sit at its own P_k^t, not the simulator's.
    tracked = guide.replace(q=ps.joint_range[1], tracked=jnp.asarray(True))
    np.testing.assert_allclose(
        G.guided_grasps(tracked, ps.joint_range[0]).pos,
        blueprint.grasp_set(p, ps, KinematicParams(q=ps.joint_range[1])).pos, atol=1e-6)


def test_a_grasp_set_of_another_size_is_refused_by_name():
    drawer = library.get("prismatic_drawer")
    p = drawer.sample(jax.random.PRNGKey(0))
    ps = drawer.structural_params(p)

    @dataclasses.dataclass(frozen=True, eq=False)
    class FewGrasps(type(drawer)):
        name: str = "few_grasps"

        def grasp_set(self, *args):
            return jax.tree.map(lambda x: x[:4], super().grasp_set(*args))

    few = FewGrasps()
    with pytest.raises(ValueError, match="'few_grasps' has 4 grasps"):
        G.true_guide(few, p, ps, jnp.float32(0.0))

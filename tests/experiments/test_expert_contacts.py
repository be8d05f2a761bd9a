"""experiments.expert_contacts: where the scripted expert's hand first runs into the object."""

import pytest

from experiments import expert_contacts
from sage_jax import tasks


def _first_contacts_on_the_pot(contacts: str, gripper: str) -> list[dict | None]:
    """The first contact of each of two pot instances over the approach's 30 control steps."""
    env = tasks.make("kitchen_pot", contacts=contacts, gripper=gripper)
    rows = expert_contacts.first_contacts(env, expert_contacts.geom_names(env.mj_model),
                                          batch=2, seed=0, depth_m=0.001, steps=30)
    return [r["first"] for r in rows]


@pytest.mark.heavy
@pytest.mark.parametrize(("contacts", "gripper"), [("full", "position"), ("minimal", "binary")])
def test_the_first_the_hand_meets_is_the_knob_at_its_grasp(contacts, gripper):
    """The knob's grasp comes from the front and above, so with full contacts the fingers,
    opened just past the bar, meet nothing of the pot before the knob (grasped level, the open
    lower finger met the pot's wall 14 cm short of it)."""
    firsts = _first_contacts_on_the_pot(contacts, gripper)
    assert all(f is not None and f["object"].startswith("handle_") for f in firsts), firsts
    assert all(f["tcp_to_grasp_mm"] < 10 for f in firsts), firsts

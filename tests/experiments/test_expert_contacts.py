"""experiments.expert_contacts: where the scripted expert's hand first runs into the object."""

import pytest

from experiments import expert_contacts
from sage_jax import tasks


def _first_contacts(task: str, contacts: str, gripper: str) -> list[dict | None]:
    """The first contact of each of two instances over the approach's 30 control steps."""
    env = tasks.make(task, contacts=contacts, gripper=gripper, impl="jax")
    rows = expert_contacts.first_contacts(env, expert_contacts.geom_names(env.mj_model),
                                          batch=2, seed=0, depth_m=0.001, steps=30)
    return [r["first"] for r in rows]


@pytest.mark.heavy
@pytest.mark.parametrize(("task", "contacts", "gripper", "grasped"), [
    ("kitchen_pot", "full", "position", "handle_bar"),
    ("kitchen_pot", "minimal", "binary", "handle_bar"),
    ("laptop", "full", "position", "part_lid")])
def test_the_first_the_hand_meets_is_what_it_grasps_at_the_grasp(task, contacts, gripper,
                                                                 grasped):
    """With full contacts the fingers, opened just past the handle, meet nothing before it:
    the pot's knob is grasped from the front and above (grasped level, the open lower finger
    met the pot's wall 14 cm short of it), the laptop's lid over the notch in its base
    (without it, the lower finger met the base)."""
    firsts = _first_contacts(task, contacts, gripper)
    assert all(f is not None and f["object"] == grasped for f in firsts), firsts
    assert all(f["tcp_to_grasp_mm"] < 10 for f in firsts), firsts

"""experiments.expert_contacts: where the scripted expert's hand first runs into the object."""

import pytest

from experiments import expert_contacts
from sage_jax import tasks


def _first_contacts_on_the_pot(contacts: str) -> list[dict | None]:
    """The first contact of each of two pot instances over the approach's 30 control steps."""
    env = tasks.make("kitchen_pot", contacts=contacts)
    rows = expert_contacts.first_contacts(env, expert_contacts.geom_names(env.mj_model),
                                          batch=2, seed=0, depth_m=0.001, steps=30)
    return [r["first"] for r in rows]


@pytest.mark.heavy
def test_the_pots_open_lower_finger_meets_the_pot_before_the_knob():
    firsts = _first_contacts_on_the_pot("full")
    assert all(f is not None for f in firsts)
    assert {f["hand"] for f in firsts} == {"finger_right"}
    assert all(f["object"].startswith(("carcass_", "part_")) for f in firsts)
    assert all(f["tcp_to_grasp_mm"] > 50 for f in firsts)


@pytest.mark.heavy
def test_with_minimal_contacts_the_first_the_hand_meets_is_the_knob_at_its_grasp():
    firsts = _first_contacts_on_the_pot("minimal")
    assert all(f is not None and f["object"] == "handle_bar" for f in firsts)
    assert all(f["tcp_to_grasp_mm"] < 10 for f in firsts)

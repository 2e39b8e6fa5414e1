"""The closed vocabularies of the model are the constants of the built rover_stability_msgs
messages (the .msg files are the contract; rclpy's generated classes carry their constants)."""
from __future__ import annotations

import pytest

from rover_stability.model.attitude import HINT_NO_CONTACT
from rover_stability.model.contact import CASE_NAMES, ContactCase
from rover_stability.model.dynamics import Convention, inertial_sign
from rover_stability.model.margins import LEVEL_NAMES, Level
from rover_stability.model.rover_model import BACKENDS, CONVENTIONS, Backend


def test_levels_are_the_stability_margin_constants() -> None:
    from rover_stability_msgs.msg import StabilityMargin

    constants = {name: getattr(StabilityMargin, name) for name in ("OK", "WARN", "ALARM", "UNKNOWN")}
    assert {level.name: int(level) for level in Level} == constants
    assert LEVEL_NAMES == {int(v): k for k, v in constants.items()}


def test_contact_cases_are_the_normal_forces_constants() -> None:
    from rover_stability_msgs.msg import NormalForces

    constants = {name[len("CASE_"):]: getattr(NormalForces, name)
                 for name in dir(NormalForces) if name.startswith("CASE_")}
    assert {case.name: int(case) for case in ContactCase} == constants
    assert CASE_NAMES == {v: k.lower() for k, v in constants.items()}


def test_contact_hint_no_contact_is_the_terrain_constant() -> None:
    from rover_stability_msgs.msg import TerrainContact

    assert HINT_NO_CONTACT == TerrainContact.NO_CONTACT


def test_string_enums_accept_their_strings_only() -> None:
    assert Convention("physical") is Convention.PHYSICAL and CONVENTIONS == ("physical", "thesis")
    assert Backend("numpy") is Backend.NUMPY and BACKENDS == ("auto", "numba", "numpy")
    assert inertial_sign("physical") == -1.0 and inertial_sign(Convention.THESIS) == 1.0
    with pytest.raises(ValueError, match="unknown dynamics convention"):
        inertial_sign("Physical")

"""The engine-settings page matches the code, and the engine modules keep their physics numbers in
their settings dataclasses (or the scene), not inline. Nothing here steps an engine."""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

from backends.engines import settings_table
from backends.engines.settings import setting

ENGINES = Path(__file__).resolve().parents[1] / "backends" / "engines"
PHYSX_HEADING = "## PhysX (SAPIEN 3)"


def _source(engine: str) -> str:
    return (ENGINES / f"{engine}_engine.py").read_text()


def test_the_settings_page_is_the_one_the_code_generates():
    page = settings_table.PAGE.read_text()
    stale = f"docs/engine-settings.md differs from the code: run {settings_table.COMMAND}"
    if settings_table.installed("sapien"):
        assert settings_table.render() == page, stale
    else:  # PhysX's section cannot be made here; every other section still must match
        made = settings_table.join([text for heading, text in settings_table.sections() if text is not None])
        assert made == settings_table.drop_section(page, PHYSX_HEADING), stale


def test_the_page_without_physx_is_the_page_less_its_section():
    # The comparison a machine without SAPIEN makes, checked here against the full page.
    made = settings_table.join([text for heading, text in settings_table.sections()
                                if text is not None and heading != PHYSX_HEADING])
    assert made == settings_table.drop_section(settings_table.PAGE.read_text(), PHYSX_HEADING)


def test_every_setting_must_be_documented():
    @dataclass(frozen=True)
    class Undocumented:
        """Settings.

        Attributes:
            step_s: A step.
            gone: A setting that is no longer there.
        """

        step_s: float = setting(0.01)
        gain: float = setting(2.0)

    with pytest.raises(settings_table.SettingsDocError, match=r"without an Attributes entry: \['gain'\].*"
                                                              r"without a field: \['gone'\]"):
        settings_table.settings_rows(Undocumented)


def test_a_row_gives_the_unit_the_name_says_and_the_first_sentence():
    assert [settings_table.unit(n) for n in ("timestep_s", "contact_offset_m", "coupling_force_n",
                                             "finger_kp_n_per_m", "coupling_damping_n_s_per_m",
                                             "bounce_threshold_m_s", "max_angular_velocity_rad_s",
                                             "impratio")] == ["s", "m", "N", "N/m", "N s/m", "m/s", "rad/s", ""]
    assert settings_table.first_sentence("Damping (default 0.04; none).\n  More here. And here.") == (
        "Damping (default 0.04; none).")


# Attributes of the MJCF text that may hold a number written inline: rendering (lights, camera),
# placements of frames the scene fixes (pos), and structure rather than physics (which geom's
# contact parameters win, that geoms add no mass, the mimic coupling's coefficients).
MJCF_LITERAL_ATTRIBUTES = {"active", "ambient", "diffuse", "specular", "xyaxes", "pos", "priority", "density",
                           "polycoef"}


def test_the_mjcf_text_holds_no_physics_literal():
    source = _source("mujoco")
    assert not re.search(r'\b(friction|solref|solimp|solreflimit|solimplimit|condim|gravcomp|kp|kv|ctrlrange)="-?\d',
                         source)
    assert set(re.findall(r'\b(\w+)="-?\d', source)) <= MJCF_LITERAL_ATTRIBUTES


def test_pybullet_is_given_no_physics_literal():
    keywords = ("lateralFriction|spinningFriction|rollingFriction|restitution|linearDamping|angularDamping|"
                "jointDamping|collisionMargin|contactStiffness|contactDamping|frictionAnchor|maxForce|"
                "fixedTimeStep|numSolverIterations|positionGains|velocityGains")
    assert not re.search(rf"\b({keywords})=\[?\s*-?[\d.]", _source("pybullet"))


def test_physx_is_given_no_physics_literal():
    source = _source("physx")
    keywords = ("bounce_threshold|sleep_threshold|contact_offset|rest_offset|solver_position_iterations|"
                "solver_velocity_iterations|stiffness|damping|enable_pcm|enable_ccd|enable_friction_every_iteration")
    assert not re.search(rf"\b({keywords})=\s*(-?[\d.]|True|False)", source)
    attributes = "linear_damping|angular_damping|max_linear_velocity|max_angular_velocity|max_depenetration_velocity|" \
                 "friction|timestep"
    assert not re.search(rf"\.({attributes})\s*=\s*-?[\d.]", source)
    assert not re.search(r"\.(set_patch_radius|set_min_patch_radius|set_sleep_threshold|"
                         r"set_solver_position_iterations|set_solver_velocity_iterations)\(\s*-?[\d.]", source)
    assert not re.search(r"PhysxMaterial\([^)]*\d", source)


# Module-level numbers that are not physics: collision filter bits and the MJCF's gain placeholder.
NUMERIC_CONSTANTS = {
    "mujoco": {"OBJECT_BIT", "ROBOT_BIT", "TABLE_BIT", "FINGERTIP_BIT", "OBJECT_CONTYPE", "OBJECT_CONAFFINITY",
               "ROBOT_CONTYPE", "ROBOT_CONAFFINITY", "TABLE_CONTYPE", "TABLE_CONAFFINITY", "FINGERTIP_CONTYPE",
               "FINGERTIP_CONAFFINITY", "_UNSET_GAIN"},
    "pybullet": {"_DYNAMIC_FILTER", "_STATIC_FILTER"},
    "physx": {"ROBOT_GROUPS", "WORLD_GROUPS"},
}
# Float literals outside the settings dataclass that are not physics: zeros and ones (resets,
# identities, "none"), halving a size (2.0), render_view's field of view (45.0) and clip planes
# (0.02, 5.0), and the axis test of PhysX's joint frames (0.9).
FLOATS = {"mujoco": {0.0, 1.0, 2.0, 45.0}, "pybullet": {0.0, 1.0, 45.0, 0.02, 5.0},
          "physx": {0.0, 1.0, 2.0, 45.0, 0.9}}


def _numeric(node: ast.AST) -> bool:
    if isinstance(node, ast.Constant):
        return isinstance(node.value, int | float) and not isinstance(node.value, bool)
    if isinstance(node, ast.UnaryOp):
        return _numeric(node.operand)
    if isinstance(node, ast.BinOp):
        return _numeric(node.left) and _numeric(node.right)
    if isinstance(node, ast.Tuple | ast.List):
        return bool(node.elts) and all(_numeric(e) for e in node.elts)
    return False


@pytest.mark.parametrize("engine", sorted(NUMERIC_CONSTANTS))
def test_an_engine_module_keeps_its_numbers_in_its_settings(engine):
    tree = ast.parse(_source(engine))
    constants = set()
    for node in tree.body:
        if isinstance(node, ast.Assign | ast.AnnAssign) and node.value is not None and _numeric(node.value):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for target in targets:
                names = target.elts if isinstance(target, ast.Tuple) else [target]
                constants |= {n.id for n in names if isinstance(n, ast.Name)}
    assert constants <= NUMERIC_CONSTANTS[engine], "make these settings fields (or scene facts)"
    in_settings = {id(n) for node in tree.body if isinstance(node, ast.ClassDef) and node.name.endswith("Settings")
                   for n in ast.walk(node)}
    floats = {n.value for n in ast.walk(tree) if id(n) not in in_settings
              and isinstance(n, ast.Constant) and isinstance(n.value, float)}
    assert floats <= FLOATS[engine], "make these settings fields (or scene facts)"

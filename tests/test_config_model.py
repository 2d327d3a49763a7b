"""config/exoskeleton.yaml validation: every kind of bad value is an error naming file, key and rule."""
import copy
import dataclasses

import pytest
import yaml

from hydroexo_sim.config import ConfigError, config_path, load_yaml
from hydroexo_sim.model import ExoModel, ExoParams

GOOD = load_yaml(config_path("exoskeleton.yaml"))


def _set(d, dotted, value):
    keys = dotted.split(".")
    for k in keys[:-1]:
        d = d[k]
    if value is _DELETE:
        del d[keys[-1]]
    else:
        d[keys[-1]] = value


_DELETE = object()

# (mutation key, new value, key expected in the message, words expected in the reason)
CASES = [
    ("links.shank.mass_kg", _DELETE, "links.shank.mass_kg", "missing"),
    ("links.shank.colour", "red", "links.shank.colour", "unknown key"),
    ("links.thigh.mass_kg", -7.0, "links.thigh.mass_kg", "must be > 0"),
    ("links.thigh.mass_kg", "seven", "links.thigh.mass_kg", "expected a number"),
    ("links.thigh.mass_kg", True, "links.thigh.mass_kg", "expected a number"),
    ("links.upper_body.inertia_kg_m2", float("nan"), "links.upper_body.inertia_kg_m2", "finite"),
    ("cylinders.piston_area_m2", [3e-4, 3e-4], "cylinders.piston_area_m2", "expected 3 elements"),
    ("cylinders.annulus_area_m2", [1e-4, 4e-4, 1e-4], "cylinders.annulus_area_m2[1]", "must be < piston area"),
    ("cylinders.chamber2_volume_at_zero_m3", [2e-5, 0.0, 8e-5], "cylinders.chamber2_volume_at_zero_m3[1]", "must be > 0"),
    ("hydraulics.supply_pressure_Pa", 1.0e4, "hydraulics.supply_pressure_Pa", "must exceed tank pressure"),
    ("hydraulics.bulk_modulus_Pa", 0, "hydraulics.bulk_modulus_Pa", "must be > 0"),
    ("contact.stiffness_x_N_per_m", -500.0, "contact.stiffness_x_N_per_m", "must be > 0"),
    ("valves", "none", "valves", "expected a mapping"),
    ("joint_damping_N_m_s_per_rad", [5, -1, 5], "joint_damping_N_m_s_per_rad[1]", "must be >= 0"),
    ("links.shank.com_normal_m", 0.01, "links.shank.com_normal_m", "must be 0"),
    ("shank_load.at_m", 0.9, "shank_load.at_m", "beyond the shank length"),
    ("gravity", 9.81, "gravity", "unknown key"),
]


@pytest.mark.parametrize("key,value,where,reason", CASES, ids=[f"{c[0]}={c[1]!r}"[:60] for c in CASES])
def test_bad_model_value_is_named(tmp_path, key, value, where, reason):
    data = copy.deepcopy(GOOD)
    _set(data, key, value)
    path = tmp_path / "exo.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as err:
        ExoParams.from_yaml(path)
    msg = str(err.value)
    assert msg.startswith(str(path) + ": " + where + ":"), msg
    assert reason in msg, msg


def test_syntax_error_and_missing_file_are_config_errors(tmp_path):
    bad = tmp_path / "broken.yaml"
    bad.write_text("links: [unclosed\n")
    with pytest.raises(ConfigError, match=r"broken.yaml: <file>: not valid YAML \(line"):
        ExoModel.from_yaml(bad)
    with pytest.raises(ConfigError, match="cannot read"):
        ExoModel.from_yaml(tmp_path / "nope.yaml")
    scalar = tmp_path / "scalar.yaml"
    scalar.write_text("42\n")
    with pytest.raises(ConfigError, match="top level must be a mapping"):
        ExoModel.from_yaml(scalar)


def test_yaml12_exponent_floats_are_numbers(tmp_path):
    """`5e7` (YAML 1.2 style) must read as a number, not as the string PyYAML would give."""
    text = config_path("exoskeleton.yaml").read_text().replace("5.0e+7", "5e7")
    assert "5e7" in text
    path = tmp_path / "exo.yaml"
    path.write_text(text)
    assert ExoParams.from_yaml(path).Ps == 5e7


def test_default_model_has_the_papers_numbers():
    p = ExoParams.default()
    assert (p.m_s, p.m_t, p.m_ub) == (3.25, 7.0, 47.5)
    assert (p.L_s, p.L_t, p.L_Gs, p.L_Gt, p.L_Gub, p.h_Gub) == (0.4987, 0.4287, 0.2828, 0.2431, 0.1885, -0.05)
    assert (p.I_s, p.I_t, p.I_ub) == (0.0738, 0.1342, 2.9676)
    assert tuple(p.A1) == (3.1416e-4, 3.1416e-4, 6.1575e-4)
    assert tuple(p.A2) == (1.1310e-4, 1.1310e-4, 4.6181e-4)
    assert tuple(p.Vh1) == (9.8960e-5, 9.8960e-5, 1.9396e-4)
    assert tuple(p.Vh2) == (2.0595e-5, 2.0595e-5, 8.4096e-5)
    assert (p.Ps, p.beta_e, p.Pr, p.u_max) == (5e7, 8.7e7, 1e5, 10.0)
    assert tuple(p.K) == (500.0, 500.0, 50.0) and p.L_c == 0.30
    with pytest.raises(dataclasses.FrozenInstanceError):  # parameters are immutable
        p.m_s = 1.0
    with pytest.raises(ValueError, match="read-only"):
        p.A1[0] = 1.0

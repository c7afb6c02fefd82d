"""Parameter files: every bad input names the key, its unit and its bound."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from eha_ctrl.errors import ParamError
from eha_ctrl.paramfile import dumps, flatten, load, load_toml, replace, unit_of
from hil.plant.params import RigParams, default_rig_path, load_rig

REF = default_rig_path().read_text()


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "rig.toml"
    p.write_text(text)
    return p


def test_reference_rig_loads_with_derived_areas() -> None:
    rig = load_rig()
    assert rig.cylinder.area_piston == pytest.approx(3.117e-3, rel=1e-3)
    assert rig.cylinder.area_annulus == pytest.approx(2.099e-3, rel=1e-3)
    assert rig.cylinder.alpha == pytest.approx(0.673, rel=1e-3)
    dv = (rig.cylinder.area_piston - rig.cylinder.area_annulus) * rig.cylinder.stroke
    assert dv == pytest.approx(0.356e-3, rel=1e-2)  # differential volume, docs/physics.md
    assert dataclasses.is_dataclass(rig) and isinstance(rig, RigParams)
    with pytest.raises(dataclasses.FrozenInstanceError):
        rig.cylinder.bore = 0.1  # type: ignore[misc]


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("bore = 0.063 ", "bore = 2.0 "),
         r"key 'cylinder.bore' \[m\]: expected 0.005 <= value <= 0.5, but got 2.0"),
        (("bore = 0.063 ", "bor = 0.063 "), r"unknown key 'cylinder.bor' \(expected one of"),
        (("bore = 0.063 ", "bore = \"big\" "),
         r"key 'cylinder.bore' \[m\]: expected a number, but got 'big'"),
        (("load_count = 2 ", "load_count = 2.5 "),
         r"key 'rig.load_count' \[-\]: expected an integer, but got 2.5"),
        (("rod = 0.036 ", "rod = 0.07 "), r"cylinder.rod.*expected value < cylinder.bore"),
        (("[friction]", "[friktion]"), r"unknown key 'friktion'"),
    ],
)
def test_bad_values_name_key_unit_and_bound(tmp_path: Path, edit: tuple[str, str],
                                            message: str) -> None:
    old, new = edit
    assert old in REF
    with pytest.raises(ParamError, match=message):
        load_toml(RigParams, write(tmp_path, REF.replace(old, new, 1)))


def test_missing_key_is_named_with_its_unit(tmp_path: Path) -> None:
    text = "\n".join(line for line in REF.splitlines() if not line.startswith("stroke ="))
    with pytest.raises(ParamError, match=r"missing key 'cylinder.stroke' \[m\]"):
        load_toml(RigParams, write(tmp_path, text))


def test_invalid_toml_and_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ParamError, match="invalid TOML"):
        load_toml(RigParams, write(tmp_path, "[cylinder\nbore = 1"))
    with pytest.raises(ParamError, match="cannot read"):
        load_toml(RigParams, tmp_path / "nope.toml")


def test_dump_round_trip_and_replace(tmp_path: Path) -> None:
    rig = load_rig()
    text = dumps(rig, header="round trip")
    assert "# [m] piston diameter" in text
    again = load_toml(RigParams, write(tmp_path, text))
    assert again == rig
    changed = replace(rig, {"friction.coulomb_pos": 350.0})
    assert changed.friction.coulomb_pos == 350.0 and rig.friction.coulomb_pos == 300.0
    with pytest.raises(ParamError, match="unknown key 'friction.nope'"):
        replace(rig, {"friction.nope": 1.0})
    with pytest.raises(ParamError, match="expected 0.0 <= value"):
        replace(rig, {"friction.viscous": -1.0})
    assert unit_of(RigParams, "pump.displacement") == "m^3/rev"
    assert flatten(rig)["oil.bulk_modulus"] == 1.2e9


def test_load_rejects_non_table() -> None:
    with pytest.raises(ParamError, match="expected a table"):
        load(RigParams, {"cylinder": 3})

"""The MPC's outputs come from the plant by role (issue 12, done-when 1).

A plant whose clutch element is called ``clutch_damper`` (and whose vehicle node is ``body``) runs
``simulate --controller mpc`` through the command line, and gives exactly the scores of the plant
it renames: nothing in the design or the simulation depends on element or node names.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from throttlectl.cli.main import main
from throttlectl.errors import ControllerFileError
from throttlectl.plant.driveline import load_plant
from throttlectl.strategies.controller_file import load_controller_dict

BUNDLED = Path(__file__).resolve().parents[1] / "plants" / "genta_ex31_1.toml"


def renamed_plant(tmp_path: Path) -> Path:
    """``genta_ex31_1_si`` with the clutch renamed ``clutch_damper`` and the vehicle node ``body``.

    ``extends`` replaces arrays of tables whole (plants/README.md, "Inheritance"), so an inherited
    element cannot be renamed in place: the file restates ``[[nodes]]`` and ``[[elements]]``,
    copied from the bundled base with the names changed, and inherits everything else."""
    text = BUNDLED.read_text()
    network = text[text.index("[[nodes]]"):text.index("\n[vehicle]")]
    for old, new in (('name = "clutch"', 'name = "clutch_damper"'),
                     ('name = "vehicle"', 'name = "body"'),
                     ('"tread_1", "vehicle"', '"tread_1", "body"'),
                     ('"tread_2", "vehicle"', '"tread_2", "body"')):
        assert old in network
        network = network.replace(old, new)
    path = tmp_path / "renamed.toml"
    path.write_text(f'extends = "genta_ex31_1_si"\nname = "renamed"\n\n{network}')
    return path


def simulate_json(capsys, *argv):
    code = main(["simulate", *argv, "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out)


def test_renamed_clutch_runs_mpc_and_changes_nothing(tmp_path, capsys):
    path = renamed_plant(tmp_path)
    plant = load_plant(path)
    assert "clutch" not in [el.name for el in plant.elements]
    ctl = load_controller_dict({"type": "mpc", "parameters": {}}, plant=plant)
    assert ctl.model.output_names == ("vehicle_accel_mps2", "clutch_damper_torque_Nm")

    renamed = simulate_json(capsys, str(path), "--controller", "mpc")
    original = simulate_json(capsys, "genta_ex31_1_si", "--controller", "mpc")
    assert renamed["diagnostics"]["solver_failures"] == 0
    for key, value in original["scores"].items():
        assert renamed["scores"][key] == pytest.approx(value, rel=1e-9, abs=1e-12), key


def test_unknown_output_element_names_the_field(tmp_path, capsys):
    path = renamed_plant(tmp_path)
    plant = load_plant(path)
    with pytest.raises(ControllerFileError) as err:
        load_controller_dict({"type": "mpc", "parameters": {"shaft_torque_element": "clutch"}},
                             plant=plant, source="mine.toml")
    assert err.value.field == "parameters.shaft_torque_element"
    assert "clutch_damper" in err.value.reason
    controller = tmp_path / "mine.toml"
    controller.write_text('type = "mpc"\n[parameters]\nshaft_torque_element = "clutch"\n')
    code = main(["simulate", str(path), "--controller", str(controller)])
    _, stderr = capsys.readouterr()
    assert code == 2
    assert stderr.count("\n") == 1 and "parameters.shaft_torque_element" in stderr


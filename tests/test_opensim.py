"""OpenSim import on the two real MoBL-ARMS 4.1 models: the unscaled one gives back the bundled
pilot's anatomy (transcribed from that very file), the scaled one a consistent other pilot.

Tolerances are half a unit in the last decimal that default_pilot.toml transcribes: f0 to
0.1 N, l0 and tendon slack to 0.1 mm, pennation to 1 deg, attachment points to 1e-5 m, the
merged forearm (ref 3.2) to 1e-6; humerus and hand numbers are copied in full."""
from pathlib import Path

import numpy as np
import pytest

from pilotbdft.analysis.linear.modal import linearize, modes
from pilotbdft.io import load_model
from pilotbdft.io.opensim import PHANTOM_MASS, load_opensim, read_osim
from pilotbdft.pilot.assembly import build_pilot_model
from pilotbdft.pilot.params import PilotDataError, load_pilot

# the two reference models ship with the tests (tests/data/opensim, Apache-2.0): no skip
REF = Path(__file__).resolve().parent / "data" / "opensim"
UNSCALED, SCALED = REF / "MOBL_ARMS_41.osim", REF / "MOBL_ARMS_41_Scaled.osim"


def test_reference_models_are_in_the_checkout():
    assert UNSCALED.is_file() and SCALED.is_file() and (REF / "LICENSE").is_file()


@pytest.fixture(scope="module")
def default():
    return load_pilot()


@pytest.fixture(scope="module")
def unscaled():
    return load_model(UNSCALED)


@pytest.fixture(scope="module")
def scaled():
    return load_opensim(SCALED)


def test_unscaled_model_gives_back_the_default_anatomy(default, unscaled):
    for name in ("humerus",):
        a, b = default.bodies[name], unscaled.bodies[name]
        assert b.mass == a.mass
        np.testing.assert_allclose(b.com, a.com, atol=1e-12)
        np.testing.assert_allclose(b.inertia, a.inertia, atol=1e-12)
    f, g = default.bodies["forearm"], unscaled.bodies["forearm"]
    assert g.mass == pytest.approx(f.mass, abs=5e-6)
    np.testing.assert_allclose(g.com, f.com, atol=5e-7)
    np.testing.assert_allclose(g.inertia, f.inertia, atol=5e-7)
    np.testing.assert_allclose(unscaled.bodies["stick"].inertia, default.bodies["stick"].inertia, atol=1e-6)
    for j in default.joints:
        np.testing.assert_allclose(unscaled.joints[j].position_in_parent,
                                   default.joints[j].position_in_parent, atol=5e-7)
    np.testing.assert_allclose(unscaled.stick.pivot, default.stick.pivot, atol=1e-6)
    np.testing.assert_allclose(unscaled.gravity, default.gravity, rtol=1e-12)
    assert [m.label for m in unscaled.muscles] == [m.label for m in default.muscles]
    for a, b in zip(default.muscles, unscaled.muscles):
        assert b.mobl_names == a.mobl_names and b.enabled == a.enabled
        assert b.f0 == pytest.approx(a.f0, abs=0.05), a.label
        assert b.l0 == pytest.approx(a.l0, abs=5e-5) and b.tendon_slack == pytest.approx(a.tendon_slack, abs=5e-5)
        assert b.pennation_deg == pytest.approx(a.pennation_deg, abs=0.5), a.label
        np.testing.assert_allclose(b.origin, a.origin, atol=5e-6 + 1e-12, err_msg=a.label)
        np.testing.assert_allclose(b.insertion, a.insertion, atol=5e-6 + 1e-12, err_msg=a.label)


def test_unscaled_import_has_the_default_models_modes(default, unscaled):
    """Second check, through the equations: the linearised arm + stick has the same modes."""
    out = []
    for p in (default, unscaled):
        pm = build_pilot_model(p)
        eq = pm.equations()
        pv = eq.param_vector({"kp": 0.5, "a0": np.full(16, 0.05)})
        f, z = modes(linearize(eq, eq.state_vector(pm.initial_state(0.0)), pv)[0])
        out.append((f[f < 20], z[f < 20]))
    (fa, za), (fb, zb) = out
    assert fa.size == fb.size > 0
    np.testing.assert_allclose(fb, fa, rtol=1e-4)
    np.testing.assert_allclose(zb, za, rtol=1e-3, atol=1e-5)


def test_import_report_states_what_was_dropped(unscaled):
    rep = unscaled.data["meta"]["opensim_import"]
    d = rep["dropped"]
    assert d["bodies_frozen_into_airframe_kg"] == {"clavicle": 0.156, "scapula": 0.70396}
    assert set(d["phantom_bodies"]) == {"clavphant", "scapphant", "humphant", "humphant1", "proximal_row"}
    m = read_osim(UNSCALED)
    assert len(m.muscles) == 50
    assert len(d["muscles"]) + len(rep["kept"]["muscles"]) == 50     # 28 dropped + 22 heads
    assert "TRI" in d["wrap_objects"]["TRIlong"] and d["via_points"]["BIClong"] == 8
    assert d["inactive_conditional_points"]["LAT1"]                   # inactive at q = 0
    assert any("CoordinateLimitForce" in f for f in d["other_forces"])
    assert rep["kept"]["bodies"] == {"humerus": ["humerus"], "forearm": ["ulna", "radius"],
                                     "hand": ["hand"]}
    assert all(m.bodies[b][0] < PHANTOM_MASS for b in d["phantom_bodies"])
    # every number is traced to the imported file
    sid = next(k for k, v in unscaled.sources.items() if "read by pilotbdft.io.opensim" in v)
    assert unscaled.source_of["bodies.humerus.mass"].startswith(sid)
    assert unscaled.source_of["muscles[BIC].heads[BIClong].f0"].startswith(sid)


def test_scaled_model_differs_plausibly(unscaled, scaled):
    # OpenSim's scale tool: one mass factor for every segment, f0 unchanged, l0 and tendon
    # slack scaled together by each path's length change, segment lengths by a few percent
    factors = [scaled.bodies[b].mass / unscaled.bodies[b].mass for b in ("humerus", "forearm")]
    hand = scaled.data["hand"]["mass"]["value"] / unscaled.data["hand"]["mass"]["value"]
    assert factors[0] == pytest.approx(factors[1], rel=1e-9) == pytest.approx(hand, rel=1e-9)
    assert 0.8 < factors[0] < 1.2 and abs(factors[0] - 1) > 1e-3
    for a, b in zip(unscaled.muscles, scaled.muscles):
        assert b.f0 == pytest.approx(a.f0, rel=1e-12)
        assert b.l0 / a.l0 == pytest.approx(b.tendon_slack / a.tendon_slack, rel=2e-3), a.label
        assert 0.9 < b.l0 / a.l0 < 1.1
    seg = lambda p: np.array([np.linalg.norm(p.joints[j].position_in_parent) for j in ("elbow", "wrist")])
    ratio = seg(scaled) / seg(unscaled)
    assert np.all((0.9 < ratio) & (ratio < 1.1)) and np.any(np.abs(ratio - 1) > 0.01)
    # the grip still meets the wrist: the pivot moves with the longer forearm
    grip = scaled.stick.pivot + scaled.stick.grip_in_stick
    np.testing.assert_allclose(grip, scaled.posture.wrist, atol=1e-9)
    assert np.linalg.norm(scaled.stick.pivot - unscaled.stick.pivot) > 0.005


@pytest.mark.parametrize("text, problem", [
    ("<OpenSimDocument><Nothing/></OpenSimDocument>", "not an OpenSim 4 model"),
    ("<OpenSimDocument", "not valid OpenSim XML")], ids=["no model", "not XML"])
def test_not_an_opensim_model(tmp_path, text, problem):
    bad = tmp_path / "x.osim"
    bad.write_text(text)
    with pytest.raises(PilotDataError, match=problem):
        load_model(bad)


def test_a_model_without_a_table4_muscle_is_refused(tmp_path):
    text = UNSCALED.read_text().replace('<Millard2012EquilibriumMuscle name="BRA">',
                                        '<Millard2012EquilibriumMuscle name="BRAX">')
    path = tmp_path / "nobra.osim"
    path.write_text(text)
    with pytest.raises(PilotDataError, match="no muscle 'BRA'"):
        load_model(path)


def test_imported_model_round_trips_through_json(scaled, tmp_path):
    from pilotbdft.io.model_json import write_model_json
    from test_model_json import assert_same_params
    back = load_model(write_model_json(scaled, tmp_path / "scaled.json"))
    assert_same_params(scaled, back)
    assert back.data["meta"]["opensim_import"]["model"] == "MoBL_ARMS_module5_scaled"


def _xml_counts(path, kept):
    """Muscles, wraps and path points counted in the XML itself (ElementTree, not the importer)."""
    import xml.etree.ElementTree as ET
    forces = ET.parse(path).getroot().find("Model").find("ForceSet").find("objects")
    muscles = {f.get("name"): f for f in forces if f.find("GeometryPath") is not None
               and f.find("max_isometric_force") is not None}
    wraps = {n: len(list(muscles[n].iter("PathWrap"))) for n in kept}
    points = {n: len(muscles[n].find("GeometryPath").find("PathPointSet").find("objects")) for n in kept}
    return set(muscles), wraps, points


@pytest.mark.parametrize("path", [UNSCALED, SCALED])
def test_import_report_text_counts_what_the_file_holds(path):
    import tomllib
    from pilotbdft.io.opensim import opensim_data
    from pilotbdft.pilot.params import DEFAULT_PILOT_FILE
    rep = opensim_data(path)["meta"]["opensim_import"]
    text, kept = rep["summary"], rep["kept"]["muscles"]
    names, wraps, points = _xml_counts(path, kept)
    with open(DEFAULT_PILOT_FILE, "rb") as fh:
        template = tomllib.load(fh)
    table4 = {h["mobl_name"] for m in template["muscles"] for h in m["heads"]}
    assert set(kept) == table4 & names and set(rep["dropped"]["muscles"]) == names - table4
    n_wrapped = sum(1 for v in wraps.values() if v)
    assert f"wrapping surfaces of {n_wrapped} muscles ({sum(wraps.values())} wraps)" in text
    inactive = rep["dropped"]["inactive_conditional_points"]
    vias = sum(points[n] - 2 - len(inactive.get(n, [])) for n in kept)   # all but the two ends
    assert f"{vias} via points" in text
    assert f"{len(names - table4)} other muscles" in text
    assert f"{len(kept)} muscle paths into {len(set(kept.values()))} muscles" in text
    assert text.startswith(f"OpenSim import of {path.name}")


def test_filled_in_quantities_are_the_templates_and_nothing_read_is_among_them(default):
    from pilotbdft.io.opensim import opensim_data
    data = opensim_data(UNSCALED)
    filled = data["meta"]["opensim_import"]["filled_from_template"]
    assert filled["file"] == "default_pilot.toml"
    paths = set(filled["quantities"])
    assert {f"posture.{k}" for k in ("shoulder_flexion", "shoulder_adduction",
                                     "humeral_internal_rotation", "elbow_flexion")} <= paths
    assert {f"joints.{j}.{k}" for j in ("shoulder", "elbow", "wrist")
            for k in ("stiffness", "damping")} <= paths
    assert all(p.split(".")[0] in ("posture", "stick", "joints") for p in paths)
    # whatever the importer wrote names the OpenSim file as its source: never "filled"
    sid = next(k for k, v in data["sources"].items() if "read by pilotbdft.io.opensim" in v)
    read = {p for p, src in load_opensim(UNSCALED, quiet=True).source_of.items() if src.startswith(sid)}
    assert {"joints.shoulder.position_in_parent", "bodies.humerus.mass"} <= read
    assert not read & paths
    assert paths <= set(default.source_of)   # the same path spelling as the data's sources
    assert "posture (4)" in data["meta"]["opensim_import"]["summary"]


def test_import_prints_the_report_once_and_every_export_carries_it(tmp_path, capsys, monkeypatch):
    import json
    import tomllib
    import xml.etree.ElementTree as ET
    from pilotbdft.cli import main
    from pilotbdft.io import opensim
    monkeypatch.setattr(opensim, "_ANNOUNCED", set())
    model = ["--model", str(SCALED)]
    assert main(["model", "export", *model, "--out", str(tmp_path / "m.json")]) == 0
    err = capsys.readouterr().err
    summary = load_opensim(SCALED, quiet=True).data["meta"]["opensim_import"]["summary"]
    assert err.count("OpenSim import of") == 1 and f"pilotbdft: {summary}" in err
    doc = json.loads((tmp_path / "m.json").read_text())
    assert doc["input"]["meta"]["opensim_import"]["summary"] == summary
    assert main(["model", "export", "--format", "mjcf", *model, "--out", str(tmp_path / "m.xml")]) == 0
    xml = (tmp_path / "m.xml").read_text()
    ET.fromstring(xml)   # still well-formed
    assert summary in xml
    out = tmp_path / "s.toml"
    assert main(["model", "scale", *model, "--stature", "1.75", "--mass", "75", "--sex", "m",
                 "--out", str(out)]) == 0
    with open(out, "rb") as fh:
        assert tomllib.load(fh)["meta"]["opensim_import"]["summary"] == summary
    assert capsys.readouterr().err.count("OpenSim import of") == 0   # once per file and process

"""Pilot-model JSON interchange: export -> import gives the same parameters, the same
equations and the same linearisation; the schema and the stated conventions hold."""
import dataclasses
import json

import jsonschema
import numpy as np
import pytest

from pilotbdft.analysis.linear.modal import linearize
from pilotbdft.io import load_model
from pilotbdft.io.model_json import (CONVENTIONS, SCHEMA_VERSION, export_model, load_model_json,
                                     schema, write_model_json)
from pilotbdft.pilot.assembly import build_pilot_model
from pilotbdft.pilot.params import (DEFAULT_PILOT_FILE, PilotDataError, load_pilot, rotation_x,
                                    with_overrides)

_SKIP = {"path", "data", "overrides"}


def assert_same_params(a, b):
    """Every physical field identical (exact floats), recursively."""
    for f in dataclasses.fields(a):
        if f.name not in _SKIP:
            _same(getattr(a, f.name), getattr(b, f.name), f.name)


def _same(x, y, key):
    if dataclasses.is_dataclass(x):
        for f in dataclasses.fields(x):
            _same(getattr(x, f.name), getattr(y, f.name), f"{key}.{f.name}")
    elif isinstance(x, dict):
        assert set(x) == set(y), key
        for k in x:
            _same(x[k], y[k], f"{key}.{k}")
    elif isinstance(x, (list, tuple)):
        assert len(x) == len(y), key
        for i, (u, v) in enumerate(zip(x, y)):
            _same(u, v, f"{key}[{i}]")
    elif isinstance(x, np.ndarray):
        np.testing.assert_array_equal(x, y, err_msg=key)
    else:
        assert x == y, key


@pytest.fixture(scope="module")
def pilot():
    return load_pilot()


@pytest.fixture(scope="module")
def exported(pilot, tmp_path_factory):
    return write_model_json(pilot, tmp_path_factory.mktemp("json") / "pilot.json")


def test_round_trip_gives_identical_params(pilot, exported):
    back = load_model(exported)
    assert_same_params(pilot, back)
    assert back.data == pilot.data           # the input data itself survives JSON
    # the reloaded model is a full citizen: overrides rebuild from its own data, not a TOML
    q = with_overrides(back, {"stick": {"length": 0.55}})
    assert q.stick.length == 0.55 and q.bodies["humerus"].mass == pilot.bodies["humerus"].mass


@pytest.mark.parametrize("with_pilot", [True, False])
def test_round_trip_gives_identical_equations(pilot, exported, with_pilot):
    a = build_pilot_model(pilot, with_pilot=with_pilot)
    b = build_pilot_model(load_model_json(exported), with_pilot=with_pilot)
    ea, eb = a.equations(), b.equations()
    assert ea.state_names == eb.state_names and ea.param_names == eb.param_names
    xa, xb = ea.state_vector(a.initial_state(0.01)), eb.state_vector(b.initial_state(0.01))
    np.testing.assert_array_equal(xa, xb)
    p = ea.param_vector({"alpha": 2.0, **({"kp": 0.5, "a0": np.full(16, 0.05)} if with_pilot else {})})
    Aa, Ba = linearize(ea, xa, p)
    Ab, Bb = linearize(eb, xb, p)
    np.testing.assert_array_equal(Aa, Ab)
    np.testing.assert_array_equal(Ba, Bb)


def test_overrides_are_merged_into_the_export(tmp_path):
    p = load_pilot(overrides={"muscles": {"DELT1": {"enabled": True}},
                              "joints": {"wrist": {"stiffness": [3.0, 3.0, 5.0]}}})
    back = load_model(write_model_json(p, tmp_path / "p.json"))
    assert_same_params(p, back)
    assert back.overrides == {} and len(back.enabled_muscles) == 17
    np.testing.assert_array_equal(back.joints["wrist"].stiffness, [3.0, 3.0, 5.0])


def test_file_follows_its_schema_and_names_no_install_path(pilot, exported):
    jsonschema.Draft202012Validator.check_schema(schema())
    doc = json.loads(exported.read_text())
    jsonschema.validate(doc, schema())
    assert doc["schema_version"] == SCHEMA_VERSION and doc["origin"] == DEFAULT_PILOT_FILE.name
    text = exported.read_text()
    assert str(DEFAULT_PILOT_FILE.parent) not in text and str(exported.parent) not in text
    assert set(doc["conventions"]) >= set(schema()["properties"]["conventions"]["required"])


def test_stated_conventions_match_the_numbers(exported):
    """The resolved numbers obey the laws the conventions state (read from the file only)."""
    doc = json.loads(exported.read_text())
    res, conv = doc["resolved"], doc["conventions"]
    assert "2 v^T K v" in conv["joint_spring"] and "R_p^T R_c R_rest^T" in conv["joint_spring"]
    post = res["posture"]
    R = {"airframe": np.eye(3), "humerus": np.array(post["R_humerus"]),
         "forearm": np.array(post["R_forearm"]), "stick": np.array(post["R_stick"])}
    for j in res["joints"].values():   # rest rotation = R_p^T R_c at the reference posture
        np.testing.assert_allclose(j["rest_rotation"], R[j["parent"]].T @ R[j["child"]], atol=1e-15)
    # R_humerus = Rx(adduction) Rz(flexion) Ry(internal rotation), as stated
    a = post["angles"]
    c, s = np.cos, np.sin
    Rz = lambda t: np.array([[c(t), -s(t), 0], [s(t), c(t), 0], [0, 0, 1]])
    Ry = lambda t: np.array([[c(t), 0, s(t)], [0, 1, 0], [-s(t), 0, c(t)]])
    np.testing.assert_allclose(R["humerus"], rotation_x(a["shoulder_adduction"]) @ Rz(a["shoulder_flexion"])
                               @ Ry(a["humeral_internal_rotation"]), atol=1e-15)
    st = res["stick"]
    assert st["spring"] == pytest.approx(st["force_gradient"] * st["length"] ** 2)
    k_net = st["spring"] + st["gravity_stiffness"]
    assert st["damping"] == pytest.approx(2 * st["damping_ratio"] * np.sqrt(k_net * st["lever_inertia_about_axis"]))
    assert st["natural_frequency_hz"] == pytest.approx(np.sqrt(k_net / st["lever_inertia_about_axis"]) / (2 * np.pi))
    # the stick body is lever + hand; the bare-lever fields exclude the hand
    hand = doc["input"]["hand"]["mass"]["value"]
    assert res["bodies"]["stick"]["mass"] == pytest.approx(st["lever_mass"] + st["grip_mass"] + hand)
    # the wrist joins the forearm to the grip point (0, L, 0) of the stick
    np.testing.assert_allclose(res["joints"]["wrist"]["position_in_child"], [0, st["length"], 0])


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["resolved"]["bodies"]["humerus"].update(mass=2.5), "resolved.bodies.humerus.mass"),
    (lambda d: d.update(schema_version=2), "schema_version"),
    (lambda d: d["input"]["muscles"][0]["heads"][0]["f0"].pop("unit"), "input.muscles.0.heads.0.f0"),
    (lambda d: d["input"]["stick"]["length"].update(value=-1.0), "stick.length"),
])
def test_bad_files_name_the_key(pilot, tmp_path, edit, message):
    doc = export_model(pilot)
    edit(doc)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(PilotDataError, match=message.replace(".", r"\.")):
        load_model(path)


def test_load_model_dispatch(tmp_path):
    assert load_model(DEFAULT_PILOT_FILE).stick.length == load_model(None).stick.length
    for name, msg in (("m.xml", "unknown model format"), ("missing.json", "no such file")):
        if name.endswith(".xml"):
            (tmp_path / name).write_text("<x/>")
        with pytest.raises(PilotDataError, match=msg):
            load_model(tmp_path / name)
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(PilotDataError, match="not valid JSON"):
        load_model(tmp_path / "broken.json")


def test_conventions_cover_the_documented_topics():
    """Every documented topic is present, and two of its claims are checked against the
    model: gravity along -y of the airframe (frames), and the excitation's d'Alembert
    force -m a(t) with gravity m g at each centre of mass, so that an airframe
    acceleration a without gravity gives exactly the rates of gravity g = -a without
    acceleration, at any state (here a perturbed pose, all 16 muscles active)."""
    for topic in ("joint_spring", "rotations", "inertia", "stick", "hand", "excitation",
                  "initial_pose", "pivot", "versioning"):
        assert len(CONVENTIONS[topic]) > 40, topic
    assert "lateral = airframe z" in CONVENTIONS["excitation"] and "-m a(t)" in CONVENTIONS["excitation"]
    assert "beta = 20" in CONVENTIONS["pivot"]
    assert "gravity along -y" in CONVENTIONS["frames"]
    params = load_pilot()
    assert params.gravity[1] < 0 and params.gravity[0] == params.gravity[2] == 0
    a = np.array([0.3, -0.5, 1.0])
    pm_a = build_pilot_model(params, gravity=False)
    pm_g = build_pilot_model(dataclasses.replace(params, gravity=-a))
    eq_a, eq_g = pm_a.equations(), pm_g.equations()
    assert eq_a.state_names == eq_g.state_names
    x0 = eq_a.state_vector(pm_a.initial_state(0.05))
    x = x0 + 1e-3 * np.random.default_rng(0).standard_normal(x0.size)
    u_a = np.zeros(eq_a.u.numel())
    u_a[eq_a.input_slices["airframe_accel"]] = a
    setting = {"a0": np.full(16, 0.05), "kp": 0.5}
    r_a = np.array(eq_a.function("ode")(0.0, x, u_a, eq_a.param_vector(setting))).ravel()
    r_g = np.array(eq_g.function("ode")(0.0, x, np.zeros(eq_g.u.numel()),
                                        eq_g.param_vector(setting))).ravel()
    assert np.max(np.abs(r_a)) > 1.0
    np.testing.assert_allclose(r_a, r_g, rtol=1e-12, atol=1e-9)


def test_population_sampling_works_from_a_json_model(pilot, exported):
    from pilotbdft.analysis.population.sampling import pilot_document, sample_population
    s = sample_population(2, seed=1)
    row = {k: s[k].values[0].item() for k in s.data_vars if s[k].dims == ("pilot",)}
    assert pilot_document(row, load_model(exported)) == pilot_document(row, pilot)

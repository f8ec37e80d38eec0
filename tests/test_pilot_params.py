"""Tests of the pilot data file and its loader (pure numpy, fast)."""
import json
import math
import re

import numpy as np
import pytest

from pilotbdft.pilot.params import (
    DEFAULT_PILOT_FILE, PilotDataError, load_pilot, muscle_geometry_at_reference, with_overrides,
)

TABLE4 = ["PECM2", "PECM1", "PECM3", "LAT1", "LAT2", "LAT3", "FCR", "FCU", "ECR", "ECU",
          "BIC", "TRIlong", "TRIlatmed", "BRA", "BRD", "PT"]
DELTOID = {"muscles": {f"DELT{i}": {"enabled": True} for i in (1, 2, 3)}}


@pytest.fixture(scope="module")
def pilot():
    return load_pilot()


def _T(xx, yy, zz, xy, xz, yz):
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def _is_rotation(R):
    return np.allclose(R.T @ R, np.eye(3), atol=1e-12) and math.isclose(np.linalg.det(R), 1.0)


# ------------------------------------------------------------------ default file
def test_default_file_loads_with_table4_muscles(pilot):
    enabled = pilot.enabled_muscles
    assert [m.label for m in enabled] == TABLE4
    assert [m.number for m in enabled] == list(range(1, 17))
    assert {m.number for m in pilot.muscles} == set(range(1, 20))
    assert pilot.alpha_joints == ("shoulder", "wrist")
    assert set(pilot.bodies) == {"humerus", "forearm", "stick"}
    assert np.allclose(pilot.gravity, [0, -9.80665, 0])


def test_deltoid_enabled_by_override():
    p = load_pilot(overrides=DELTOID)
    assert len(p.enabled_muscles) == 19
    assert all(m.optional for m in p.enabled_muscles if m.label.startswith("DELT"))


def test_body_pairs(pilot):
    pairs = {m.number: (m.origin_body, m.insertion_body) for m in pilot.muscles}
    expect = {**{n: ("airframe", "humerus") for n in (1, 2, 3, 4, 5, 6, 17, 18, 19)},
              **{n: ("humerus", "stick") for n in (7, 8, 9, 10)},
              **{n: ("airframe", "forearm") for n in (11, 12)},
              **{n: ("humerus", "forearm") for n in (13, 14, 15, 16)}}
    assert pairs == expect


def test_combined_heads(pilot):
    bic, tri, ecr = pilot.muscle("BIC"), pilot.muscle("TRIlatmed"), pilot.muscle("ECR")
    assert bic.mobl_names == ("BIClong", "BICshort") and math.isclose(bic.f0, 841.9)
    assert tri.mobl_names == ("TRIlat", "TRImed") and math.isclose(tri.f0, 1435.0)
    assert math.isclose(tri.l0, 0.1138)
    assert ecr.mobl_names == ("ECRL",) and math.isclose(ecr.f0, 337.3)
    # f0-weighted origin of the biceps lies between the two heads' origins
    w = 525.1 / 841.9
    expect = w * np.array([-0.03924, 0.00347, 0.14795]) + (1 - w) * np.array([0.00467, -0.01231, 0.13475])
    assert np.allclose(bic.origin, expect)
    with_ecrb = load_pilot(overrides={"muscles": {"ECR": {"heads": {"ECRB": {"include": True}}}}})
    assert math.isclose(with_ecrb.muscle(9).f0, 337.3 + 252.5)


# --------------------------------------------------------------------- kinematics
def test_posture_rotations_are_proper(pilot):
    ps = pilot.posture
    for R in (ps.R_humerus, ps.R_forearm, ps.R_stick, *(j.rest_rotation for j in pilot.joints.values())):
        assert _is_rotation(R)
    # elbow flexion is about the humerus z axis
    rel = ps.R_humerus.T @ ps.R_forearm
    assert np.allclose(rel[:, 2], [0, 0, 1]) and np.allclose(rel[2, :], [0, 0, 1])


def test_joint_centres_and_segment_lengths(pilot):
    ps = pilot.posture
    assert np.allclose(ps.shoulder, [-0.017555, -0.007, 0.170])
    assert math.isclose(np.linalg.norm(ps.elbow - ps.shoulder), 0.2907, abs_tol=5e-5)
    assert math.isclose(np.linalg.norm(ps.wrist - ps.elbow), 0.2581, abs_tol=5e-5)
    # forearm forward-down to a grip in front of the body, near the midline
    assert ps.wrist[0] > ps.elbow[0] > ps.shoulder[0] and ps.wrist[1] < ps.elbow[1] + 0.02
    assert abs(ps.wrist[2]) < 0.08


def test_every_joint_closes_at_reference(pilot):
    """Parent-side and child-side joint points coincide in the airframe (incl. the grip)."""
    ps = pilot.posture
    for j in pilot.joints.values():
        a = ps.to_airframe(j.parent, j.position_in_parent)
        b = ps.to_airframe(j.child, j.position_in_child)
        assert np.allclose(a, b, atol=1e-12), j.name


def test_wrist_from_forward_kinematics_is_grip(pilot):
    st, ps = pilot.stick, pilot.posture
    assert np.allclose(st.grip_in_stick, [0, st.length, 0])
    assert np.allclose(st.pivot + st.grip_in_stick, ps.wrist)
    assert np.allclose(st.axis, [1, 0, 0])


def test_hand_points_moved_to_stick_frame(pilot):
    """p_stick = elbow + R_f p_ulna - pivot (section 2.3 native FCR insertion)."""
    ps, fcr = pilot.posture, pilot.muscle("FCR")
    native = np.array([0.03363, -0.28700, 0.04315])
    expect = ps.elbow + ps.R_forearm @ native - pilot.stick.pivot
    assert np.allclose(fcr.insertion, expect)


# ------------------------------------------------------------------------ inertia
def test_forearm_inertia_matches_ulna_plus_radius():
    """Independent check of ref 3.2 from the raw MoBL ulna and radius of ref 3.1."""
    p = load_pilot()
    mu, cu = 1.1053, np.array([0.00971783, -0.0959509, 0.024286])
    Iu = _T(0.00541309, 0.00115318, 0.00494361, 0.00031686, -0.00007615, 0.00109169)
    mr, cr = 0.23359, np.array([0.0004, -0.011503, 0.019999]) + [0.0336341, -0.181559, 0.0156]
    Ir = _T(0.00043855, 0.00008859, 0.00040258, 0.00003014, -0.00000424, 0.00006418)
    m = mu + mr
    c = (mu * cu + mr * cr) / m
    shift = lambda mm, d: mm * (d @ d * np.eye(3) - np.outer(d, d))  # noqa: E731
    I = Iu + shift(mu, cu - c) + Ir + shift(mr, cr - c)
    fa = p.bodies["forearm"]
    assert math.isclose(fa.mass, m, rel_tol=1e-5)
    assert np.allclose(fa.com, c, atol=1e-6) and np.allclose(fa.inertia, I, atol=1e-6)


def test_stick_body_parallel_axis(pilot):
    """Stick body = tube + grip mass + hand, checked about the hinge axis term by term."""
    st, body, ps = pilot.stick, pilot.bodies["stick"], pilot.posture
    L, r = st.length, st.lever_radius
    hand_c = ps.elbow + ps.R_forearm @ np.array([0.019379, -0.311056, 0.046204]) - st.pivot
    hand_I = ps.R_forearm @ _T(0.00011, 0.00006, 0.00015, 0.0000009, -0.0000002, 0.000012) @ ps.R_forearm.T
    i_lever = st.lever_mass * (L**2 / 3 + r**2 / 2) + st.grip_mass * L**2
    i_hand = hand_I[0, 0] + 0.5819 * (hand_c[1] ** 2 + hand_c[2] ** 2)
    c = body.com
    I_pivot = body.inertia + body.mass * (c @ c * np.eye(3) - np.outer(c, c))
    assert math.isclose(st.lever_inertia_about_axis, i_lever, rel_tol=1e-12)
    assert math.isclose(I_pivot[0, 0], i_lever + i_hand, rel_tol=1e-9)
    assert math.isclose(body.mass, st.lever_mass + st.grip_mass + 0.5819)
    # about the pivot, the smallest principal moment exceeds the COM one (parallel axis)
    assert np.linalg.eigvalsh(I_pivot)[0] >= np.linalg.eigvalsh(body.inertia)[0]
    assert I_pivot[0, 0] >= body.mass * (c[1] ** 2 + c[2] ** 2)
    assert np.all(np.linalg.eigvalsh(body.inertia) > 0)


def test_stick_feel_and_pivot_modes(pilot):
    st, m = pilot.stick, pilot.bodies["stick"].mass
    assert 87.6 <= st.force_gradient <= 350.3  # S6
    assert math.isclose(st.spring, st.force_gradient * st.length**2)
    assert st.equivalent_grip_mass < 2.3  # S7, bare lever
    c = pilot.bodies["stick"].com
    i_total = pilot.bodies["stick"].inertia[0, 0] + m * (c[1] ** 2 + c[2] ** 2)
    assert i_total / st.length**2 < 2.3  # with the lumped hand too
    k_net = st.spring + st.gravity_stiffness
    zeta = st.damping / (2 * math.sqrt(k_net * st.lever_inertia_about_axis))
    assert math.isclose(zeta, st.damping_ratio)
    assert math.sqrt(st.pivot_stiffness / m) / (2 * math.pi) > 200  # far above 80 Hz
    assert 0.5 < st.pivot_damping / (2 * math.sqrt(st.pivot_stiffness * m)) < 1.0


# ----------------------------------------------------------------------- muscles
# MoBL-ARMS 4.1 ActiveForceLengthCurve (shared/reference/upper-limb-parameters.md, S1):
# active force only for normalised fibre lengths in [0.4327, 1.595]
MOBL_FIBRE_MIN, MOBL_FIBRE_MAX = 0.4327, 1.595


def test_muscle_reference_lengths(pilot):
    """Straight-line reference length against bounds stated by MoBL-ARMS: with a rigid
    tendon the fibre length is l_ref - l_s, and a MoBL muscle can only pull for fibre
    lengths in [0.4327, 1.595] l0, so l_s + 0.4327 l0 <= l_ref <= l_s + 1.595 l0.
    Muscles that wrap in MoBL (pectoralis, latissimus, TRIlong, deltoid) keep only the
    upper bound (and l_ref > 0): their straight line cuts the thorax/humeral head, so it
    is shorter than the MoBL path, never longer."""
    p = load_pilot(overrides=DELTOID)
    by_number = {m.number: m for m in p.muscles}
    geometry = muscle_geometry_at_reference(p)
    assert len(geometry) == 19
    for g in geometry:
        mu = by_number[g.number]
        assert g.l0_plus_slack == pytest.approx(mu.l0 + mu.tendon_slack)
        upper = mu.tendon_slack + MOBL_FIBRE_MAX * mu.l0
        lower = 0.0 if mu.wraps_in_mobl else mu.tendon_slack + MOBL_FIBRE_MIN * mu.l0
        assert lower < g.length <= upper, (g.label, lower, g.length, upper)
    # the bound is not vacuous: the wrapping muscles are the ones the lower bound would reject
    short = {g.label for g in geometry
             if g.length < by_number[g.number].tendon_slack + MOBL_FIBRE_MIN * by_number[g.number].l0}
    assert short <= {m.label for m in p.muscles if m.wraps_in_mobl}


def test_muscle_geometry_uses_posture(pilot):
    g = {x.label: x for x in muscle_geometry_at_reference(pilot)}
    assert set(g) == set(TABLE4)
    fcr = g["FCR"]
    assert np.allclose(fcr.insertion, pilot.stick.pivot + pilot.muscle("FCR").insertion)


# --------------------------------------------------------------- units/overrides
def test_unit_aliases_convert(tmp_path):
    text = DEFAULT_PILOT_FILE.read_text()
    text = text.replace('mass = { value = 1.99757, unit = "kg"', 'mass = { value = 1997.57, unit = "g"')
    text = text.replace('com = { value = [0.018064, -0.140141, -0.012746], unit = "m"',
                        'com = { value = [18.064, -140.141, -12.746], unit = "mm"')
    text = text.replace('value = [20.0, 10.0, 20.0], unit = "N*m/rad"',
                        f'value = [{20 * math.pi / 180}, {10 * math.pi / 180}, {20 * math.pi / 180}], unit = "N·m/deg"')
    f = tmp_path / "units.toml"
    f.write_text(text)
    p, ref = load_pilot(f), load_pilot()
    assert math.isclose(p.bodies["humerus"].mass, ref.bodies["humerus"].mass)
    assert np.allclose(p.bodies["humerus"].com, ref.bodies["humerus"].com)
    assert np.allclose(p.joints["shoulder"].stiffness, [20, 10, 20])


def test_overrides_and_sources(pilot):
    p = load_pilot(overrides={"joints": {"wrist": {"stiffness": [3.0, 3.0, 5.0]}},
                              "posture": {"elbow_flexion": math.radians(70)},
                              "alpha_joints": ["shoulder", "elbow", "wrist"]})
    assert np.allclose(p.joints["wrist"].stiffness, [3, 3, 5])
    assert p.source_of["joints.wrist.stiffness"] == "override"
    assert math.isclose(p.posture.angles["elbow_flexion"], math.radians(70))
    assert np.allclose(p.stick.pivot + p.stick.grip_in_stick, p.posture.wrist)
    assert p.alpha_joints == ("shoulder", "elbow", "wrist")
    q = with_overrides(p, {"stick": {"length": 0.6}})
    assert math.isclose(q.stick.length, 0.6) and np.allclose(q.joints["wrist"].stiffness, [3, 3, 5])
    assert pilot.source_of["bodies.humerus.mass"].startswith("S1")
    assert all(s for s in pilot.source_of.values())


def _assert_fields_equal(obj, d, where):
    """Every dataclass field of `obj` equals its JSON value exactly (floats round-trip
    through JSON without loss; arrays become nested lists)."""
    import dataclasses
    fields = [f.name for f in dataclasses.fields(obj)]
    assert set(d) == set(fields), where
    for name in fields:
        v = getattr(obj, name)
        if dataclasses.is_dataclass(v):
            _assert_fields_equal(v, d[name], f"{where}.{name}")
        elif isinstance(v, dict):
            continue
        elif np.asarray(v).dtype.kind in "fiu" and not isinstance(v, bool):
            np.testing.assert_array_equal(np.asarray(d[name], float), np.asarray(v, float),
                                          err_msg=f"{where}.{name}")
        else:
            assert d[name] == (list(v) if isinstance(v, tuple) else v), f"{where}.{name}"


def test_to_dict_is_json(pilot):
    """to_dict survives a JSON round trip holding every field of every body, joint,
    muscle, the stick and the posture, number for number (not one mass and a count)."""
    d = json.loads(json.dumps(pilot.to_dict()))
    assert set(d["bodies"]) == set(pilot.bodies) and set(d["joints"]) == set(pilot.joints)
    for k, b in pilot.bodies.items():
        _assert_fields_equal(b, d["bodies"][k], f"bodies.{k}")
    for k, j in pilot.joints.items():
        _assert_fields_equal(j, d["joints"][k], f"joints.{k}")
    _assert_fields_equal(pilot.stick, d["stick"], "stick")
    _assert_fields_equal(pilot.posture, d["posture"], "posture")
    assert [m["label"] for m in d["muscles"]] == [m.label for m in pilot.muscles]
    for m, dm in zip(pilot.muscles, d["muscles"]):
        _assert_fields_equal(m, dm, f"muscles.{m.label}")
    np.testing.assert_array_equal(d["gravity"], np.asarray(pilot.gravity, float))
    assert len(d["muscles"]) == 19 and d["alpha_joints"] == ["shoulder", "wrist"]


def test_explicit_matching_pivot_is_accepted(tmp_path, pilot):
    pv = pilot.stick.pivot
    f = _variant(tmp_path, "# pivot = {", f'pivot = {{ value = [{pv[0]:.6f}, {pv[1]:.6f}, {pv[2]:.6f}], '
                 'unit = "m", source = "assumption: test" }\n# ')
    assert np.allclose(load_pilot(f).stick.pivot, pv, atol=1e-6)


# ---------------------------------------------------------------------- bad files
def _variant(tmp_path, old, new, count=1):
    text = DEFAULT_PILOT_FILE.read_text()
    assert old in text, old
    f = tmp_path / "variant.toml"
    f.write_text(text.replace(old, new, count))
    return f


HUM_MASS = 'mass = { value = 1.99757, unit = "kg"'
HUM_INERTIA = "value = [0.0122776, 0.00255133, 0.0125789, -0.00034741, -0.0002325, 0.0012293]"
BAD = {
    "missing key": (re.compile(r"^mass = \{ value = 1\.99757.*\n", re.M), "", "bodies.humerus.mass", "missing"),
    "wrong unit": (HUM_MASS, 'mass = { value = 1.99757, unit = "m"', "bodies.humerus.mass", "wrong unit"),
    "unknown unit": (HUM_MASS, 'mass = { value = 1.99757, unit = "lb"', "bodies.humerus.mass", "wrong unit"),
    "negative mass": (HUM_MASS, 'mass = { value = -1.99757, unit = "kg"', "bodies.humerus.mass", "positive"),
    "non-finite": (HUM_MASS, 'mass = { value = nan, unit = "kg"', "bodies.humerus.mass", "non-finite"),
    "non-PD inertia": (HUM_INERTIA, "value = [0.0122776, -0.00255133, 0.0125789, 0, 0, 0]",
                       "bodies.humerus.inertia", "positive definite"),
    "triangle": (HUM_INERTIA, "value = [0.001, 0.001, 0.01, 0, 0, 0]", "bodies.humerus.inertia", "triangle"),
    "vector size": ("com = { value = [0.018064, -0.140141, -0.012746]", "com = { value = [0.018064, -0.140141]",
                    "bodies.humerus.com", "wrong size"),
    "missing source": (', source = "S1 MoBL-ARMS 4.1, humerus (ref 3.1)" }', " }", "bodies.humerus.mass", "source"),
    "unknown body": ('origin_body = "humerus"\ninsertion_body = "stick"', 'origin_body = "hand"\ninsertion_body = "stick"',
                     "muscles[FCR].origin_body", "unknown body"),
    "unknown joint body": ('parent = "forearm"', 'parent = "radius"', "joints.wrist.parent", "unknown body"),
    "duplicate number": ("number = 2\n", "number = 1\n", "muscles[PECM1].number", "duplicate"),
    "typo key": ("lever_mass = {", "levr_mass = {", "stick.lever_mass", "missing"),
    "unreachable pivot": ("# pivot = {", 'pivot = { value = [0.292, -0.757, 0.030], unit = "m", '
                          'source = "assumption: test" }\n# ', "stick.pivot", "wrist"),
    "out of reach": ("# pivot = {", 'pivot = { value = [1.0, -0.5, 0.0], unit = "m", '
                     'source = "assumption: test" }\n# ', "stick.pivot", "upper arm + forearm"),
    "unknown alpha joint": ('alpha_joints = ["shoulder", "wrist"]', 'alpha_joints = ["shoulder", "knee"]',
                            "alpha_joints", "unknown joint"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_file_names_the_key(tmp_path, case):
    old, new, key, what = BAD[case]
    if isinstance(old, re.Pattern):
        text = DEFAULT_PILOT_FILE.read_text()
        assert old.search(text)
        f = tmp_path / "variant.toml"
        f.write_text(old.sub(new, text, count=1))
    else:
        f = _variant(tmp_path, old, new)
    with pytest.raises(PilotDataError) as err:
        load_pilot(f)
    msg = str(err.value)
    assert key in msg and what in msg, msg
    assert err.value.key == key


def test_unknown_key_is_reported(tmp_path):
    f = _variant(tmp_path, "grip_mass = {", "grip_mas = { value = 1, unit = \"kg\", source = \"assumption: x\" }\ngrip_mass = {")
    with pytest.raises(PilotDataError, match=r"stick\.grip_mas: unknown key"):
        load_pilot(f)


def test_bad_overrides():
    with pytest.raises(PilotDataError, match=r"bodies\.humerus\.mass"):
        load_pilot(overrides={"bodies": {"humerus": {"mass": -1.0}}})
    with pytest.raises(PilotDataError, match=r"muscles\[DELT9\]"):
        load_pilot(overrides={"muscles": {"DELT9": {"enabled": True}}})

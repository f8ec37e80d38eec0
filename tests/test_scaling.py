"""Anthropometric scaling: de Leva's table, identity, proportional geometry, reach."""
import math

import numpy as np
import pytest

from pilotbdft.pilot.params import load_pilot
from pilotbdft.pilot.scaling import (Subject, UnreachableGrip, de_leva_segment, default_subject,
                                     scale_pilot, write_pilot)


def test_de_leva_reproduces_table_4_for_the_reference_subjects():
    """Table 4 (pilot-anthropometry.md 3.1), typed here from the table, at the reference
    samples (men 73.0 kg, 1.741 m; women 61.9 kg, 1.735 m): mean lengths, mass %, CoM %
    from the PROXIMAL joint (not biobuddy's 1 - x) and radii (female hand r_sag 53.1 %,
    not Visual3D's 63.1 %)."""
    table = {  # (sex, segment): length mm, mass %, CoM %, r_sag, r_trans, r_long %
        ("m", "upper_arm"): (281.7, 2.71, 57.72, 28.5, 26.9, 15.8),
        ("f", "upper_arm"): (275.1, 2.55, 57.54, 27.8, 26.0, 14.8),
        ("m", "forearm"): (268.9, 1.62, 45.74, 27.6, 26.5, 12.1),
        ("f", "forearm"): (264.3, 1.38, 45.59, 26.1, 25.7, 9.4),
        ("m", "hand"): (86.2, 0.61, 79.00, 62.8, 51.3, 40.1),
        ("f", "hand"): (78.0, 0.56, 74.74, 53.1, 45.4, 33.5)}
    ref = {"m": (1.741, 73.0), "f": (1.735, 61.9)}
    for (sex, seg), (L, m, c, *r) in table.items():
        got = de_leva_segment(seg, sex, *ref[sex])
        mass = m / 100 * ref[sex][1]
        assert got.length == pytest.approx(L / 1000, rel=1e-12)
        assert got.mass == pytest.approx(mass, rel=1e-12)
        assert got.com == pytest.approx(c / 100 * L / 1000, rel=1e-12)
        for I, ri in zip(got.moments, r):
            assert I == pytest.approx(mass * (ri / 100 * L / 1000) ** 2, rel=1e-12)


def _same_data(a, b, rtol=1e-12, atol=1e-15):
    for name in a.bodies:
        for attr in ("mass", "com", "inertia"):
            np.testing.assert_allclose(getattr(a.bodies[name], attr), getattr(b.bodies[name], attr),
                                       rtol=rtol, atol=atol, err_msg=f"{name}.{attr}")
    for name in a.joints:
        for attr in ("position_in_parent", "position_in_child", "stiffness", "damping", "rest_rotation"):
            np.testing.assert_allclose(getattr(a.joints[name], attr), getattr(b.joints[name], attr),
                                       rtol=rtol, atol=atol, err_msg=f"{name}.{attr}")
    for attr in ("pivot", "spring", "damping", "grip_in_stick"):
        np.testing.assert_allclose(getattr(a.stick, attr), getattr(b.stick, attr), rtol=rtol, atol=atol)
    for attr in ("R_humerus", "R_forearm", "shoulder", "elbow", "wrist"):
        np.testing.assert_allclose(getattr(a.posture, attr), getattr(b.posture, attr), rtol=rtol, atol=atol)
    assert len(a.muscles) == len(b.muscles)
    for ma, mb in zip(a.muscles, b.muscles):
        for attr in ("origin", "insertion", "f0", "l0", "tendon_slack", "pennation_deg"):
            np.testing.assert_allclose(getattr(ma, attr), getattr(mb, attr), rtol=rtol, atol=atol,
                                       err_msg=f"{ma.label}.{attr}")


def test_scaling_the_default_pilot_to_its_own_subject_returns_the_default_data(tmp_path):
    base = load_pilot()
    sp = scale_pilot(default_subject())
    _same_data(sp.params, base)
    # and through the written file (units and sources kept, tomli-w round trip)
    path = write_pilot(sp.raw, tmp_path / "pilot.toml")
    _same_data(load_pilot(path), base)
    assert "scaled" in load_pilot(path).source_of["bodies.humerus.mass"]


def test_default_subject_is_de_leva_consistent_with_the_file():
    """The default subject's de Leva arm mass is the file's arm mass (by construction) and
    its stature is a plausible adult male one (ANSUR II men 1.756 +- 0.069 m)."""
    ref, base = default_subject(), load_pilot()
    arm = sum(de_leva_segment(s, "m", ref.stature, ref.mass).mass for s in ("upper_arm", "forearm", "hand"))
    hand = 0.5819  # MoBL hand, lumped into the stick body
    assert arm == pytest.approx(base.bodies["humerus"].mass + base.bodies["forearm"].mass + hand, rel=1e-12)
    assert abs(ref.stature - 1.756) < 2 * 0.069


def test_segment_lengths_move_attachment_points_proportionally():
    base, ref = load_pilot(), default_subject()
    L_u = np.linalg.norm(base.joints["elbow"].position_in_parent)
    L_f = np.linalg.norm(base.joints["wrist"].position_in_parent)
    sp = scale_pilot(Subject(ref.stature, ref.mass, "m", upper_arm=1.1 * L_u, forearm=0.9 * L_f))
    p = sp.params
    np.testing.assert_allclose(p.joints["elbow"].position_in_parent, 1.1 * base.joints["elbow"].position_in_parent, rtol=1e-12)
    np.testing.assert_allclose(p.joints["wrist"].position_in_parent, 0.9 * base.joints["wrist"].position_in_parent, rtol=1e-12)
    checked = 0
    for a, b in zip(p.muscles, base.muscles):
        for end in ("origin", "insertion"):
            body = getattr(a, f"{end}_body")
            factor = {"humerus": 1.1, "forearm": 0.9}.get(body)
            if factor:  # humerus frame origin = GH, forearm frame origin = elbow
                np.testing.assert_allclose(getattr(a, end), factor * getattr(b, end), rtol=1e-12)
                checked += 1
    assert checked >= 16
    # same body mass and sex: segment masses unchanged, inertia ~ k^2 (geometric similarity)
    assert p.bodies["humerus"].mass == pytest.approx(base.bodies["humerus"].mass, rel=1e-12)
    np.testing.assert_allclose(p.bodies["humerus"].inertia, 1.21 * base.bodies["humerus"].inertia, rtol=1e-12)
    # the cockpit is fixed: same pivot and grip, the wrist is on the grip
    np.testing.assert_allclose(p.stick.pivot, base.stick.pivot, rtol=0, atol=1e-15)
    np.testing.assert_allclose(p.posture.wrist, base.posture.wrist, rtol=0, atol=1e-6)


def test_mass_and_strength_laws():
    ref = default_subject()
    heavy = scale_pilot(Subject(ref.stature, 1.3 * ref.mass, "m")).params
    base = load_pilot()
    for name in ("humerus", "forearm"):
        assert heavy.bodies[name].mass == pytest.approx(1.3 * base.bodies[name].mass, rel=1e-12)
    for a, b in zip(heavy.muscles, base.muscles):
        assert a.f0 == pytest.approx(b.f0 * 1.3 ** (2 / 3), rel=1e-12)
        assert a.l0 == pytest.approx(b.l0, rel=1e-12)
    vol = scale_pilot(Subject(ref.stature, 1.3 * ref.mass, "m"), strength_law="volume").params
    V = lambda m: 47.05 * m * ref.stature + 1289.6
    assert vol.muscles[0].f0 == pytest.approx(base.muscles[0].f0 * V(1.3 * ref.mass) / V(ref.mass), rel=1e-12)


def test_small_female_pilot_reaches_with_a_new_posture_and_shorter_muscles():
    base = load_pilot()
    p = scale_pilot(Subject(1.62, 55.0, "f")).params
    np.testing.assert_allclose(p.posture.wrist, base.posture.wrist, atol=1e-6)
    assert p.posture.angles["elbow_flexion"] < base.posture.angles["elbow_flexion"]  # shorter arm: straighter
    assert all(a.l0 < b.l0 for a, b in zip(p.muscles, base.muscles))
    # female mass fractions: humerus 2.55 % of 55 kg vs 2.71 % of the reference's mass
    ref = default_subject()
    assert p.bodies["humerus"].mass == pytest.approx(base.bodies["humerus"].mass * 0.0255 * 55 / (0.0271 * ref.mass))


def test_a_pilot_who_cannot_reach_the_grip_is_reported():
    with pytest.raises(UnreachableGrip, match=r"cannot reach the grip.*stature 1\.300 m"):
        scale_pilot(Subject(1.30, 40.0, "f"))


@pytest.mark.parametrize("kw, msg", [
    (dict(stature=175, mass=80, sex="m"), "stature must be between"),
    (dict(stature=1.75, mass=-3, sex="m"), "mass must be between"),
    (dict(stature=1.75, mass=math.nan, sex="m"), "mass must be between"),
    (dict(stature=1.75, mass=80, sex="x"), "sex must be 'm' or 'f'"),
])
def test_bad_subjects_give_one_clear_message(kw, msg):
    with pytest.raises(ValueError, match=msg):
        Subject(**kw)


def test_near_the_reach_limit_a_pilot_either_reaches_or_is_reported():
    """Statures across the reach limit (about 1.46 m for women): every pilot either has its
    wrist on the grip with finite angles, or raises UnreachableGrip; nothing else (an earlier
    optimiser returned NaN angles at the limit)."""
    base = load_pilot()
    outcomes = []
    for h in np.arange(1.44, 1.505, 0.01):
        try:
            p = scale_pilot(Subject(float(h), 50.0, "f")).params
        except UnreachableGrip:
            outcomes.append("unreachable")
            continue
        assert all(np.isfinite(v) for v in p.posture.angles.values())
        np.testing.assert_allclose(p.posture.wrist, base.posture.wrist, rtol=0, atol=1e-9)
        outcomes.append("reached")
    assert outcomes[0] == "unreachable" and outcomes[-1] == "reached"
    assert outcomes == sorted(outcomes, key=lambda o: o == "reached")  # one switch, monotone

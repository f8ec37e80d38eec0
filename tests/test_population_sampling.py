"""Population sampling: ANSUR II statistics, unit-safe scatter, zero spread = default pilot."""
import re

import numpy as np
import pytest

from pilotbdft.analysis.population.sampling import ANSUR_II, Spread, build_pilot, sample_population
from pilotbdft.pilot.params import DEFAULT_PILOT_FILE, load_pilot


def _physics(p):
    d = p.to_dict()
    return {k: d[k] for k in ("bodies", "joints", "stick", "muscles", "posture", "gravity")}


def _row(ds, i):
    return {k: ds[k].values[i] for k in ds.data_vars if ds[k].dims == ("pilot",)}


def test_sampled_statures_masses_and_correlation_match_ansur_ii():
    """Per sex: stature mean/SD, r(stature, ln mass) (the model's input) and r(stature, mass)
    on the raw mass scale (0.469 men, 0.534 women: a published number the log model does not
    use), within 3 standard errors: SE(mean) = SD/sqrt(n), SE(SD) ~ SD/sqrt(2n),
    SE(r) ~ (1 - r^2)/sqrt(n - 1). 4000 LHS pilots, women in ANSUR II's share (1986 of 6068)."""
    ds = sample_population(4000, seed=1)
    raw_r = {"m": 0.469, "f": 0.534}
    share = {"f": 1986 / 6068, "m": 4082 / 6068}   # the public CSVs' counts
    for sex, a in ANSUR_II.items():
        k = ds["sex"].values == sex
        n = int(k.sum())
        assert abs(n - 4000 * share[sex]) <= 1  # LHS stratifies the sex column exactly
        h, m = ds["stature"].values[k], ds["mass"].values[k]
        mu, sd = a["stature"]
        assert abs(h.mean() - mu) < 3 * sd / np.sqrt(n)
        assert abs(h.std(ddof=1) - sd) < 3 * sd / np.sqrt(2 * n)
        for r_src, x in ((a["r"], np.log(m)), (raw_r[sex], m)):
            r = np.corrcoef(h, x)[0, 1]
            assert abs(r - r_src) < 3 * (1 - r_src ** 2) / np.sqrt(n - 1), (sex, r, r_src)


def test_the_sample_is_reproducible_from_its_seed_and_stored():
    a, b = sample_population(20, seed=7), sample_population(20, seed=7)
    np.testing.assert_array_equal(a["u"].values, b["u"].values)
    assert a.attrs["seed"] == 7 and a.attrs["method"] == "lhs"
    assert not np.array_equal(a["u"].values, sample_population(20, seed=8)["u"].values)
    s = sample_population(16, seed=7, method="sobol")
    assert s["stature"].notnull().all()


def test_zero_spread_pilot_is_the_default_pilot():
    ds = sample_population(3, seed=2, spread=Spread(anthropometry=False, stiffness_cv=0,
                                                    strength_cv=0))
    base = _physics(load_pilot())
    for i in range(3):
        assert _physics(build_pilot(_row(ds, i))) == base


def test_scatter_goes_through_the_data_file_units(tmp_path):
    """The old bug: raw TOML numbers sent back as SI overrides. With the humerus mass written
    in grams and the shoulder stiffness in N*m/deg, a sampled pilot keeps 2 kg, not 2000 kg,
    and its stiffness is the base stiffness times the factor."""
    text = DEFAULT_PILOT_FILE.read_text()
    text = text.replace('mass = { value = 1.99757, unit = "kg"', 'mass = { value = 1997.57, unit = "g"')
    text = re.sub(r'stiffness = \{ value = \[20\.0, 10\.0, 20\.0\], unit = "N\*m/rad"',
                  'stiffness = { value = [0.3490658503988659, 0.17453292519943295, 0.3490658503988659], '
                  'unit = "N*m/deg"', text)
    path = tmp_path / "grams.toml"
    path.write_text(text)
    base = load_pilot(path)
    assert base.bodies["humerus"].mass == pytest.approx(1.99757)
    np.testing.assert_allclose(base.joints["shoulder"].stiffness, [20, 10, 20], rtol=1e-12)
    ds = sample_population(2, seed=3, spread=Spread(anthropometry=False))
    for i in range(2):
        row = _row(ds, i)
        p = build_pilot(row, base=path)
        assert p.bodies["humerus"].mass == pytest.approx(1.99757, rel=1e-12)
        f = row["shoulder_stiffness_factor"]
        assert f != 1.0
        np.testing.assert_allclose(p.joints["shoulder"].stiffness, base.joints["shoulder"].stiffness * f, rtol=1e-12)
        np.testing.assert_allclose([m.f0 for m in p.muscles],
                                   [m.f0 * row["strength_factor"] for m in base.muscles], rtol=1e-12)
    # with anthropometry the grams file still gives a humerus of a few kg
    ds = sample_population(2, seed=3)
    m = build_pilot(_row(ds, 0), base=path).bodies["humerus"].mass
    assert 0.8 < m < 5.0


@pytest.mark.parametrize("kw, msg", [(dict(stiffness_cv=-0.1), "stiffness-cv must be a finite spread >= 0"),
                                     (dict(kp_cv=float("nan")), "kp-cv"),
                                     (dict(female_share=1.5), "female-share"),
                                     (dict(female_share=-0.01), "female-share must be in \\[0, 1\\]"),
                                     (dict(female_share=float("nan")), "female-share")])
def test_bad_spreads_are_refused(kw, msg):
    with pytest.raises(ValueError, match=msg):
        Spread(**kw)


def test_bad_population_size_is_refused():
    with pytest.raises(ValueError, match="number of pilots"):
        sample_population(0)


@pytest.mark.parametrize("share", [0.0, 1.0])
def test_female_share_at_its_bounds_gives_one_sex(share):
    sexes = set(sample_population(50, seed=2, spread=Spread(female_share=share))["sex"].values)
    assert sexes == ({"f"} if share == 1.0 else {"m"})


def test_scaled_segment_masses_are_ratio_scaled_not_de_levas_fractions():
    """docs/population.md: segment mass = default segment mass x (de Leva fraction(sex) x body
    mass) / (male fraction x default body mass). So mass / (fraction x body mass) is the same
    for every subject: the default pilot's own ratio, MoBL's segment mass over de Leva's male
    fraction of the default subject's mass (0.93 upper arm, 1.04 forearm, 1.20 hand), not 1."""
    import tomllib
    from pilotbdft.pilot.params import DEFAULT_PILOT_FILE
    from pilotbdft.pilot.scaling import DE_LEVA, Subject, default_subject, scale_pilot
    with open(DEFAULT_PILOT_FILE, "rb") as fh:
        base = tomllib.load(fh)
    ref = default_subject()

    def kg(raw, seg):
        node = raw["hand"] if seg == "hand" else raw["bodies"][{"upper_arm": "humerus"}.get(seg, seg)]
        assert node["mass"]["unit"] == "kg"
        return float(node["mass"]["value"])

    body = {seg: (lambda raw, seg=seg: kg(raw, seg)) for seg in DE_LEVA}
    own = {seg: body[seg](base) / (DE_LEVA[seg]["m"][1] * ref.mass) for seg in DE_LEVA}
    assert own["upper_arm"] < 0.95 and own["hand"] > 1.15   # MoBL is not de Leva's split
    for subject in (Subject(1.62, 55.0, "f"), Subject(1.85, 95.0, "m"), Subject(1.70, 70.0, "f")):
        raw = scale_pilot(subject).raw
        for seg in DE_LEVA:
            ratio = body[seg](raw) / (DE_LEVA[seg][subject.sex][1] * subject.mass)
            assert ratio == pytest.approx(own[seg], rel=1e-9), (subject, seg)

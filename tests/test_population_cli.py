"""Command line: `model scale` writes a loadable data file; bad population/scale input is one line."""
import numpy as np
import pytest

from pilotbdft.cli import main
from pilotbdft.pilot.params import load_pilot


def test_model_scale_writes_a_data_file_with_units_and_sources(tmp_path, capsys):
    out = tmp_path / "pilot.toml"
    assert main(["model", "scale", "--stature", "1.62", "--mass", "55", "--sex", "f", "--out", str(out)]) == 0
    p, base = load_pilot(out), load_pilot()
    assert p.bodies["humerus"].mass < base.bodies["humerus"].mass
    np.testing.assert_allclose(p.posture.wrist, base.posture.wrist, atol=1e-6)  # same grip
    text = out.read_text()
    assert 'unit = "kg"' in text and "de Leva 1996" in text and "scaled:" in text
    assert "wrote" in capsys.readouterr().out


@pytest.mark.parametrize("argv, msg", [
    (["population", "--workers", "0"], "--workers must be >= 1"),
    (["population", "--stiffness-cv", "-0.2"], "stiffness-cv must be a finite spread >= 0"),
    (["population", "--n", "0"], "--n must be >= 1"),
    (["population", "--female-share", "1.5"], "female-share must be in [0, 1], got 1.5"),
    (["population", "--female-share", "-0.1"], "female-share must be in [0, 1]"),
    (["population", "--female-share", "nan"], "female-share must be in [0, 1], got nan"),
    (["population", "--alpha", "-1"], "alpha must be > 0"),
    (["population", "--batch", "0"], "--batch must be >= 1, got 0"),
    (["model", "scale", "--stature", "175", "--mass", "80", "--sex", "m", "--out", "x.toml"], "stature must be between"),
    (["model", "scale", "--stature", "1.75", "--mass", "80", "--sex", "x", "--out", "x.toml"], "sex must be 'm' or 'f'"),
    (["model", "scale", "--stature", "1.3", "--mass", "40", "--sex", "f", "--out", "x.toml"], "cannot reach the grip"),
])
def test_bad_input_is_one_clear_line(argv, msg, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv + (["--out", str(tmp_path / "o")] if argv[0] == "population" else [])) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pilotbdft: error:") and msg in err[0]
    assert not (tmp_path / "x.toml").exists()

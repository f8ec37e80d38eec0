"""No empty output folder is left behind by a refused run (issue 29); a folder that held
something before, or that a run filled, is kept."""
from __future__ import annotations

from pilotbdft.cli import main


def test_refused_run_leaves_no_empty_output_folder(tmp_path, capsys):
    out = tmp_path / "new" / "deeper"
    assert main(["bdft", "--a0", "0.05", "--max-cycles", "1", "--out", str(out)]) == 2
    assert "--max-cycles" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()


def test_refused_run_keeps_a_folder_that_existed(tmp_path, capsys):
    out = tmp_path / "there"
    out.mkdir()
    assert main(["bdft", "--a0", "0.05", "--max-cycles", "1", "--out", str(out)]) == 2
    assert out.is_dir()


def test_refused_run_keeps_a_folder_that_is_not_empty(tmp_path, capsys, monkeypatch):
    import pilotbdft.jobs.bdft as job
    from pilotbdft.cli._common import UserError
    out = tmp_path / "new"

    def fails_after_writing(outputs, *args, **kwargs):
        (outputs.folder / "results.sqlite").write_text("finished units")
        raise UserError("refused after some work")
    monkeypatch.setattr(job, "run_bdft", fails_after_writing)
    assert main(["bdft", "--a0", "0.05", "--freqs", "1", "--out", str(out)]) == 2
    assert (out / "results.sqlite").is_file()

"""No verb overwrites or deletes a file it did not write, or writes over its input (issue 33,
item 6)."""

from __future__ import annotations

from apomdp.cli.main import main
from apomdp.service.sessions import SessionService
from apomdp.service.store import Store
from tests.models import tiger

SPEC = """
name = "tiny"
seed = 1
[[grid]]
name = "g"
reward = "isvr"
trials = 2
iterations = 5
"""


def _site(root):
    (root / "figures").mkdir(parents=True)
    (root / "index.html").write_text("<h1>my site</h1>")
    (root / "figures" / "mine.png").write_bytes(b"my photo")


def test_run_refuses_a_folder_of_the_users_files_and_never_deletes_them(tmp_path, capsys):
    spec = tmp_path / "tiny.toml"
    spec.write_text(SPEC)
    site = tmp_path / "site"
    _site(site)
    assert main(["run", str(spec), "--out", str(site)]) == 2
    err = capsys.readouterr().err
    assert err == (
        f"apomdp run: error: --out: {site}/index.html exists and was not written by apomdp (or "
        "was changed since); move it away, choose another folder, or pass --force\n"
    )
    assert sorted(p.name for p in site.iterdir()) == ["figures", "index.html"]  # nothing new
    (site / "index.html").unlink()
    assert main(["run", str(spec), "--out", str(site)]) == 0
    assert main(["plot", str(site)]) == 0  # its own files: replaced
    assert (site / "figures" / "mine.png").read_bytes() == b"my photo"
    figures = sorted(p.name for p in (site / "figures").glob("*.png"))
    assert len(figures) == 2
    (site / "table1.md").write_text("my notes")
    capsys.readouterr()
    assert main(["plot", str(site)]) == 2
    assert "DIR: " in capsys.readouterr().err and (site / "table1.md").read_text() == "my notes"
    assert main(["plot", str(site), "--force"]) == 0
    assert (site / "table1.md").read_text() != "my notes"


def test_a_results_folder_from_before_the_record_still_replots(tmp_path):
    spec = tmp_path / "tiny.toml"
    spec.write_text(SPEC)
    out = tmp_path / "out"
    assert main(["run", str(spec), "--out", str(out)]) == 0
    (out / ".apomdp-files.json").unlink()  # as an older apomdp left it
    (out / "figures" / "stale.png").write_bytes(b"an older figure")
    assert main(["plot", str(out)]) == 0
    assert not (out / "figures" / "stale.png").exists()  # adopted as apomdp's, then stale


def test_export_never_writes_over_its_database(tmp_path, capsys):
    db = tmp_path / "s.db"
    svc = SessionService(Store(db))
    sid = svc.create({"scenario": "reduced"})
    svc.step(sid, [1, 1])
    svc.close()
    before = db.read_bytes()
    for out in (db, f"{db}-wal", tmp_path / "." / "s.db"):
        assert main(["export", sid, "--db", str(db), "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("apomdp export: error: --out: ") and "is the input --db" in err
    assert db.read_bytes() == before
    assert main(["export", sid, "--db", str(db), "--out", str(tmp_path / "s.mcap")]) == 0


def test_convert_and_solve_never_write_over_their_model(tmp_path, capsys):
    from apomdp.formats.pomdp_file import write_pomdp

    model = tmp_path / "tiger.pomdp"
    model.write_text(write_pomdp(tiger()))
    before = model.read_bytes()
    assert main(["convert", str(model), str(model)]) == 2
    assert "output: " in capsys.readouterr().err
    assert main(["solve", str(model), "--policy-out", str(model), "--quiet"]) == 2
    assert "--policy-out: " in capsys.readouterr().err
    assert model.read_bytes() == before

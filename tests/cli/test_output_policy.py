"""The output policy (issue 51, class 2; rfdan/atomic.py): a file or folder rfdan did not
make is never replaced without --force, and a symbolic link is never followed.

Each command that is named one file to write (eval --json, plot --out, show --out,
kept-report --out, store export) refuses a user's file in one line, replaces its own,
and with --force replaces the user's file or the link itself; each --out folder holding
files without rfdan's mark is refused, whatever their names."""
from __future__ import annotations

import json

import pytest

from rfdan.atomic import claim_file, written_by_rfdan
from rfdan.errors import RfdanError


def one_line(res, message: str) -> None:
    assert res.code == 2, (res.code, res.err)
    assert message in res.err and len(res.err.strip().splitlines()) == 1, res.err


EVAL = ("eval", "--controller", "scan", "--episodes", "2", "--json")


def test_eval_json_replaces_its_own_file_and_never_a_users(run_cli, tmp_path):
    mine = tmp_path / "notes.json"
    mine.write_text('{"my": "notes"}')
    one_line(run_cli(*EVAL, mine), "exists and rfdan did not write it; pass --force")
    assert mine.read_text() == '{"my": "notes"}'
    ours = tmp_path / "eval.json"
    assert run_cli(*EVAL, ours).code == 0
    assert json.loads(ours.read_text())["written_by"] == "rfdan" and written_by_rfdan(ours)
    assert run_cli(*EVAL, ours).code == 0  # rfdan's own: replaced without a word
    assert run_cli(*EVAL, mine, "--force").code == 0
    assert "cumulative_iou" in json.loads(mine.read_text())


def test_a_link_is_refused_and_with_force_replaced_never_followed(run_cli, tmp_path):
    target = tmp_path / "bashrc"
    target.write_text("the user's\n")
    link = tmp_path / "eval.json"
    link.symlink_to(target)
    one_line(run_cli(*EVAL, link), "is a symbolic link; rfdan never writes through one")
    assert run_cli(*EVAL, link, "--force").code == 0
    assert not link.is_symlink() and target.read_text() == "the user's\n"
    dangling = tmp_path / "dangling.json"
    dangling.symlink_to(tmp_path / "nowhere")
    one_line(run_cli(*EVAL, dangling), "is a symbolic link")


def test_a_device_is_written_through(run_cli):
    assert run_cli(*EVAL, "/dev/null").code == 0


@pytest.mark.parametrize("args", [
    ("show", "--out"),
    ("kept-report", "KEEP", "--budget", "quick", "--out"),
])
def test_other_named_files_follow_the_same_policy(run_cli, tmp_path, args):
    keep = tmp_path / "keep"
    keep.mkdir()
    args = tuple(str(keep) if a == "KEEP" else a for a in args)
    mine = tmp_path / "mine.png" if args[0] == "show" else tmp_path / "mine.md"
    mine.write_bytes(b"a user's file")
    one_line(run_cli(*args, mine), "exists and rfdan did not write it")
    assert mine.read_bytes() == b"a user's file"
    assert run_cli(*args, mine, "--force").code == 0
    assert written_by_rfdan(mine)  # and so the next run replaces it without --force
    assert run_cli(*args, mine).code == 0


def test_plot_refuses_a_users_png(run_cli, tmp_path):
    mine = tmp_path / "curves.png"
    mine.write_bytes(b"\x89PNG a user's picture")
    run = tmp_path / "run"
    run.mkdir()
    one_line(run_cli("plot", run, "--out", mine), "exists and rfdan did not write it")
    assert mine.read_bytes() == b"\x89PNG a user's picture"


def test_store_export_refuses_a_users_file_and_replaces_its_own(run_cli, tmp_path):
    store = tmp_path / "episodes.sqlite"
    r = run_cli("store", "sample", store, "a", "--spec", "A", "--episodes", "2")
    assert r.code == 0, r.err
    mine = tmp_path / "mine.npz"
    mine.write_bytes(b"PK a user's archive")
    one_line(run_cli("store", "export", store, mine), "exists and rfdan did not write it")
    ours = tmp_path / "ours.npz"
    assert run_cli("store", "export", store, ours).code == 0 and written_by_rfdan(ours)
    assert run_cli("store", "export", store, ours).code == 0
    assert run_cli("store", "import", tmp_path / "again.sqlite", ours).code == 0


@pytest.mark.parametrize("names", [("config.yaml", "spec.yaml"), ("report.md", "results.json"),
                                   ("settings.json",)])
def test_an_out_folder_is_never_adopted_on_file_names_alone(run_cli, tmp_path, names):
    folder = tmp_path / "mine"
    folder.mkdir()
    for name in names:
        (folder / name).write_text("the user's")
    for args in [("train", "--spec", "A", "--episodes", "8"), ("reproduce", "table2",
                                                              "--budget", "quick")]:
        one_line(run_cli(*args, "--out", folder), "holds files rfdan did not write")
    assert sorted(p.name for p in folder.iterdir()) == sorted(names)
    assert all((folder / n).read_text() == "the user's" for n in names)


def test_a_dangling_or_looping_out_link_is_one_line(run_cli, tmp_path):
    loop = tmp_path / "loop"
    loop.symlink_to(loop)
    dangling = tmp_path / "dangling"
    dangling.symlink_to(tmp_path / "nowhere")
    for link in (loop, dangling):
        one_line(run_cli("train", "--spec", "A", "--episodes", "8", "--out", link),
                 "is a symbolic link to no folder")


def test_claim_file_in_python(tmp_path):
    mine = tmp_path / "a.json"
    mine.write_text("{}")
    with pytest.raises(RfdanError, match="rfdan did not write it"):
        claim_file(mine, "--json")
    assert claim_file(mine, "--json", force=True) == mine
    assert claim_file(tmp_path / "new" / "b.json", "--json") == tmp_path / "new" / "b.json"

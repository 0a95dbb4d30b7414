"""The documentation: the results page says what its results.json files say, and every
relative link of docs/ and the README points at a file that exists."""
from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


def test_the_results_page_is_generated_from_its_results_files():
    out = subprocess.run([sys.executable, str(ROOT / "docs" / "make_results.py"), "--check"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr


def test_the_check_sees_a_changed_figure(tmp_path):
    page = (ROOT / "docs" / "results.md").read_text()
    assert "| Shared Conv. | 0.363 ± 0.074 |" in page  # the check compares this cell ...
    sys.path.insert(0, str(ROOT / "docs"))
    try:
        import make_results
    finally:
        sys.path.pop(0)
    changed = page.replace("| Shared Conv. | 0.363 ± 0.074 |", "| Shared Conv. | 0.500 ± 0.074 |")
    assert make_results.render(changed) == make_results.render(page)  # ... and rewrites it


def test_every_relative_link_in_the_docs_points_at_a_file():
    broken = []
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]:
        for target in LINK.findall(page.read_text()):
            if re.match(r"[a-z]+:", target):
                continue
            if not (page.parent / target).exists():
                broken.append(f"{page.relative_to(ROOT)} -> {target}")
    assert not broken, "broken links:\n" + "\n".join(broken)


def test_the_licence_and_citation_match_the_package():
    import configparser
    import yaml
    root = Path(__file__).resolve().parents[1]
    setup = configparser.ConfigParser()
    setup.read(root / "setup.cfg")
    assert setup["metadata"]["license"] == "MIT"
    assert (root / "LICENSE").read_text().startswith("MIT License")
    cff = yaml.safe_load((root / "CITATION.cff").read_text())
    import rfdan
    assert setup["metadata"]["version"] == "attr: rfdan.__version__"  # written once
    assert (cff["license"], cff["version"]) == ("MIT", rfdan.__version__)
    paper = cff["preferred-citation"]
    assert [a["family-names"] for a in paper["authors"]] == ["Burns", "Sundaresan", "Sequeira",
                                                             "Sadhu"]
    readme = " ".join((root / "README.md").read_text().split())
    assert paper["title"] in readme


def test_the_leaderboard_is_what_its_files_say_and_every_row_is_scored_alike():
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, str(root / "docs" / "make_leaderboard.py"), "--check"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    sys.path.insert(0, str(root / "docs"))
    try:
        import make_leaderboard
    finally:
        sys.path.pop(0)
    entries = make_leaderboard.load_entries()
    for row in entries["rows"]:
        for i, controller in enumerate(row["controllers"]):
            result = json.loads(make_leaderboard.result_path(row, i).read_text())
            # one metric: the same episodes for every controller, the one the row names
            assert (result["controller"], result["spec"], result["episodes"], result["seed"]) == \
                (controller, entries["spec"], entries["episodes"], entries["seed"]), row["name"]
            assert result["written_by"] == "rfdan"
    learned = [r for r in entries["rows"] if not r["kind"].startswith("hand-coded")
               and not r["name"].startswith("zoo:")]
    assert learned and all(len(r["controllers"]) >= 3 for r in learned)  # three seeds each
    page = (root / "docs" / "leaderboard.md").read_text()
    changed = dict(entries, rows=[dict(r) for r in entries["rows"]])
    changed["rows"][0]["name"] = "renamed"
    assert make_leaderboard.render(changed) != page  # the page follows its files

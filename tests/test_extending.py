"""docs/extending.md's worked examples run as written (a controller, a world, a DAN agent),
and its table example is tests/toy_artefact.py, which test_artefacts.py runs."""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "extending.md"
BLOCK = re.compile(r"<!-- (example|example-file): (?P<name>[\w./-]+) -->\n```python\n(?P<code>.*?)```",
                   re.S)


def examples() -> dict[str, str]:
    return {m["name"]: m["code"] for m in BLOCK.finditer(PAGE.read_text())}


def test_the_page_has_its_four_examples():
    assert list(examples()) == ["controller", "world", "agent", "tests/toy_artefact.py"]


@pytest.mark.parametrize("name", ["controller", "world", "agent"])
def test_an_example_runs_as_written(name, tmp_path):
    script = tmp_path / f"{name}.py"
    script.write_text(examples()[name])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.strip(), "an example says what it found"


def test_the_table_example_is_the_toy_artefact_the_tests_run():
    assert examples()["tests/toy_artefact.py"] == (ROOT / "tests" / "toy_artefact.py").read_text()

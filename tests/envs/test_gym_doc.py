"""docs/gym.md's Python examples run as a reader would paste them: every ```python block, in
order, in one fresh interpreter (the Minari one after the page's own `rfdan record`, at 3
episodes instead of 1,000)."""
import re
import subprocess
import sys
from pathlib import Path

import pytest

PAGE = Path(__file__).parents[2] / "docs" / "gym.md"


def test_every_python_block_of_the_gym_page_runs(tmp_path, run_cli, monkeypatch):
    pytest.importorskip("minari")
    text = PAGE.read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) >= 4
    record = re.search(r"^rfdan record (rfdan/A-expert-v0 .*)$", text, re.M).group(1).split()
    record[record.index("--episodes") + 1] = "3"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    result = run_cli("record", *record)
    assert result.code == 0, result.err
    script = tmp_path / "page.py"
    script.write_text("\n".join(blocks))
    out = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "mean instantaneous IoU over the episode: 0.407" in out.stdout  # the page's figure

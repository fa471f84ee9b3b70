"""docs/python.md's code blocks, run in order in one namespace from the repository's root
(they read data/roms and write rmse.png there: run in a temporary copy's cwd)."""

import os
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_the_examples_in_docs_python_md_run(tmp_path, monkeypatch):
    text = (ROOT / "docs" / "python.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) >= 3
    (tmp_path / "data").symlink_to(ROOT / "data")
    monkeypatch.chdir(tmp_path)
    namespace = {}
    for block in blocks:
        exec(compile(block, "docs/python.md", "exec"), namespace)
    assert (tmp_path / "rmse.png").stat().st_size > 0
    assert os.path.exists(tmp_path / "rmse.png")

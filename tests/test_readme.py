"""The README's Python snippet runs as printed."""

from __future__ import annotations

import re

from quadsim.params import REPO_ROOT


def test_readme_python_snippet_runs(capsys):
    text = (REPO_ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert blocks, "README has no python snippet"
    namespace: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), namespace)  # noqa: S102 - our own README
    assert "peak_Nm" in capsys.readouterr().out
    assert namespace["tau"].shape == (len(namespace["rec"]), 3)

"""The README's "Use it on your own demonstrations" block runs as written (on small files)."""

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"


def test_own_demonstrations_block_runs(tmp_path, monkeypatch):
    text = README.read_text()
    section = text[text.index("## Use it on your own demonstrations"):]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    assert len(code.strip().splitlines()) < 20
    t = np.linspace(0.0, 1.0, 150)
    for i in range(2):
        demo = np.column_stack([np.cos(np.pi * t), np.sin(np.pi * t)]) * 0.1 + 0.003 * i
        np.savetxt(tmp_path / f"demo{i + 1}.csv", demo, delimiter=",", header="x,y", comments="")
    monkeypatch.chdir(tmp_path)
    scope = {}
    exec(compile(code, "README", "exec"), scope)
    X, H = scope["X"], scope["H"]
    assert X.shape == (300, 2) and H.shape[1] == scope["skill"].n_states and scope["skill"].order == 2
    assert (tmp_path / "my_skill.npz").is_file()

"""README.md's ```python block runs as written."""

import pathlib


def test_readme_python_block_runs():
    readme = (pathlib.Path(__file__).resolve().parents[2] / "README.md").read_text()
    blocks = readme.split("```python\n")[1:]
    assert blocks, "README.md has no ```python block"
    for block in blocks:
        code = block.split("\n```", 1)[0]
        namespace = {}
        exec(compile(code, "README.md", "exec"), namespace)
        assert namespace["env"].reset(seed=0)[0].shape == (11,)
        assert namespace["envs"].reset(seed=0)[0].shape == (64, 27)

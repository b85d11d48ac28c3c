"""The docs' examples run as written, from a folder of one's own (not demonet's source tree)."""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def code_block(doc: str, containing: str) -> str:
    """The fenced python block of ``doc`` that contains ``containing``."""
    for block in re.findall(r"```python\n(.*?)```", doc, re.S):
        if containing in block:
            return block
    raise AssertionError(f"no python block with {containing!r}")


def test_the_plugin_testing_examples_of_plugins_md_run_from_a_plugins_own_folder(tmp_path):
    """docs/plugins.md's `demonet.testing` examples, in a folder outside the source tree, with the built-in
    implementations' names for the author's own (the recording is one demonet ships)."""
    block = code_block((ROOT / "docs" / "plugins.md").read_text(), "def test_my_vision_on_a_recording")
    block = block.replace('"my-planner"', '"bfs"').replace('"my-vision"', '"som"')
    folder = tmp_path / "demonet-my-plugin"
    (folder / "tests").mkdir(parents=True)
    (folder / "tests" / "test_example.py").write_text(block)
    res = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "tests"], cwd=folder,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-2000:]
    assert "2 passed" in res.stdout

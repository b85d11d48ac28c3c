"""Regenerate tests/data: the simulator's paper demonstrations, learned once with a recorder attached.

    .venv/bin/python scripts/make_test_data.py

Each recording holds every message of the run (frames as 320x240 JPEG, observations, motions, net).
"""

import shutil
import sys
import tempfile
from pathlib import Path

from demonet.pipeline import learn
from demonet.plugins import manager

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "tests" / "data"


def main() -> int:
    OUT.mkdir(parents=True, exist_ok=True)
    sim = manager().create("robot", "dmcontrol", {})
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("2block-exact", "2block-tap", "3block-exact", "3block-other"):
            paths = sim.demonstrate(name, Path(tmp) / name)
            learn([paths["video"]], Path(tmp) / f"model-{name}", quiet=True, record=OUT / f"{name}.mcap")
            for pic in ("initial", "final"):
                shutil.copy(paths[pic], OUT / f"{name}-{pic}.png")
            print(f"{OUT / (name + '.mcap')}: {(OUT / (name + '.mcap')).stat().st_size} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main())

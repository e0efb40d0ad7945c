"""Write the small WAM desk result the viewer and export tests load (tests/data/wam_desk.npz).

It is the README's plan: `torch-gvimp plan --scene wam_desk --out tests/data/wam_desk.npz`
(4 seeds under the default strategy). Run from the repository root:

    python scripts/make_viewer_data.py
"""
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from torch_gvimp.cli import main  # noqa: E402

if __name__ == "__main__":
    out = ROOT / "tests" / "data" / "wam_desk.npz"
    sys.exit(main(["plan", "--scene", "wam_desk", "--out", str(out), "--quiet"]))

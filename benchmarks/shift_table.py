"""The shifted-camera table of docs/results.md, from the JSON files benchmarks/shifted_camera.sh writes.

Run: python benchmarks/shift_table.py [runs/shift]
One row per camera condition: grasp success and the named object grounded, each with its Wilson 95%
interval (scipy), for the canonical view (the shipped default) and the camera's own frame.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from scipy.stats import binomtest

ROWS = [  # (file stem, what the camera is)
    ("sim", "the training camera: straight down from 0.75 m, 320x240, no noise"),
    ("d435-noise", "the same place; a D435's image (640x480) with stereo depth noise (2 mm at 0.75 m)"),
    ("high", "straight down from 0.95 m, D435 image, no noise"),
    ("tilt15", "tilted 15 degrees, D435 image, no noise"),
    ("tilt30", "tilted 30 degrees, D435 image, no noise"),
    ("sim-tilted", "tilted 15 degrees, D435 image, stereo noise (rigs/sim-tilted.toml)"),
    ("sim-tilted-30", "tilted 30 degrees, D435 image, stereo noise (rigs/sim-tilted-30.toml)"),
    ("domain-shifted", "the shifted domain: per case, beyond the training ranges (--domain shifted)"),
]


def cell(report: dict, key: str) -> str:
    settings = report["settings"].values()
    n = sum(s["n"] for s in settings)
    k = round(sum(s[key] * s["n"] / 100 for s in settings))
    ci = binomtest(k, n).proportion_ci(method="wilson")
    return f"{100 * k / n:.1f} [{100 * ci.low:.0f}-{100 * ci.high:.0f}]"


def main() -> None:
    folder = Path(sys.argv[1] if len(sys.argv) > 1 else "runs/shift")
    print("| camera | canonical view: grasp % | grounded % | camera's frame: grasp % | grounded % |")
    print("|---|---|---|---|---|")
    for stem, what in ROWS:
        cells = []
        for view in ("canonical", "camera"):
            path = folder / f"{stem}-{view}.json"
            if stem == "sim" and view == "camera":
                path = folder / "sim-canonical.json"  # the same frame either way
            if path.is_file():
                report = json.loads(path.read_text())
                cells += [cell(report, "grasp_success"), cell(report, "grounding")]
            else:
                cells += ["(not run)", ""]
        print(f"| {what} | " + " | ".join(cells) + " |")
    print("\n300 cases each (the paper's protocol, seed 4242: 150 seen and 150 unseen backgrounds); "
          "[Wilson 95% interval].")


if __name__ == "__main__":
    main()

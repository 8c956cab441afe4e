"""The shifted-camera tables of docs/results.md, from the JSON files benchmarks/shifted_camera.sh writes.

Run: python benchmarks/shift_table.py [runs/shift]
One row per camera condition: grasp success and the named object grounded, each with its Wilson 95%
interval (scipy). Table 1: the weights shipped before the randomized world (v1), canonical view against the
camera's own frame. Table 2: v1 against the weights shipped now, both with the canonical view (the default).
Table 3: the weights shipped now with the grasp step of b804d72 (the fingers 1.5 cm below the seen top, blocked
candidates turned; OUT=turns); docs/results.md sets it beside table 2's column, measured before that change.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from scipy.stats import binomtest

ROWS = [  # (file stem, what the camera is)
    ("sim", "the training camera: straight down from 0.75 m, 320x240, no noise"),
    ("d435-noise", "the same place; a D435's image (640x480) with stereo depth noise (2 mm at 0.75 m)"),
    ("d435-noise-4mm", "the same with twice the noise (4 mm at 0.75 m)"),
    ("high", "straight down from 0.95 m, D435 image, no noise"),
    ("yaw10", "turned 10 degrees about its axis and moved 3 cm, D435 image, no noise"),
    ("tilt15", "tilted 15 degrees, D435 image, no noise"),
    ("tilt30", "tilted 30 degrees, D435 image, no noise"),
    ("sim-tilted", "tilted 15 degrees, D435 image, stereo noise (rigs/sim-tilted.toml)"),
    ("sim-tilted-30", "tilted 30 degrees, D435 image, stereo noise (rigs/sim-tilted-30.toml)"),
    ("shifted-pose", "shifted domain, pose only: 0.95-1.05 m away, tilted 30-38 degrees, any yaw"),
    ("shifted-intrinsics", "shifted domain, lens only: 46-52 degrees, principal point off by up to 12 px"),
    ("shifted-lighting", "shifted domain, light only: dim ambient, strong diffuse and specular, tinted up to 30%"),
    ("shifted-depth_noise", "shifted domain, depth noise only: stereo, 3-5 mm at 0.75 m"),
    ("shifted-rgb_noise", "shifted domain, colour noise and blur only: 4-8 grey levels, blur 0.8-1.2 px"),
    ("shifted-clutter", "shifted domain, clutter only: 2-4 of pybullet_data's random meshes no training scene has"),
    ("domain-shifted", "the shifted domain: every factor at once, per case (--domain shifted)"),
]


def cell(path: Path) -> list[str]:
    if not path.is_file():
        return ["(not run)", ""]
    settings = json.loads(path.read_text())["settings"].values()
    n = sum(s["n"] for s in settings)
    out = []
    for key in ("grasp_success", "grounding"):
        k = round(sum(s[key] * s["n"] / 100 for s in settings))
        ci = binomtest(k, n).proportion_ci(method="wilson")
        out.append(f"{100 * k / n:.1f} [{100 * ci.low:.0f}-{100 * ci.high:.0f}]")
    return out


def table(folder: Path, columns: list[tuple[str, str]], header: str) -> None:
    print(header)
    print("|---|" + "---|---|" * len(columns))
    for stem, what in ROWS:
        cells = []
        for model, view in columns:
            name = "sim-canonical" if stem == "sim" else f"{stem}-{view}"  # the training camera: one frame
            cells += cell(folder / model / f"{name}.json")
        if any(c != "(not run)" and c for c in cells):
            print(f"| {what} | " + " | ".join(cells) + " |")
    print()


def main() -> None:
    folder = Path(sys.argv[1] if len(sys.argv) > 1 else "runs/shift")
    table(folder, [("v1", "canonical"), ("v1", "camera")],
          "| camera | v1, canonical view: grasp % | grounded % | v1, camera's frame: grasp % | grounded % |")
    table(folder, [("v1", "canonical"), ("shipped", "canonical")],
          "| camera | v1: grasp % | grounded % | the weights shipped now (grasp step before b804d72): grasp % | grounded % |")
    table(folder, [("turns", "canonical")], "| camera | the grasp step of b804d72: grasp % | grounded % |")
    print("The paper's protocol, seed 4242 (150 seen and 150 unseen backgrounds per 300 cases); "
          "[Wilson 95% interval].")


if __name__ == "__main__":
    main()

"""A session plan: blocks of instructions, each repeated, read from a TOML file and laid out as numbered slots.

    name = "tuesday"
    [[block]]
    instructions = ["pass the mustard bottle below the sponge", "pass the sponge"]
    repeats = 5
    scene = "demo"      # simulation only; "random" draws a seeded scene per trial

A slot is one trial to run: its number is its key in the ledger, so a resumed session knows which slots
have a finished trial. Within a block the instructions take turns (each repeat runs every instruction once),
so a stop half-way leaves every instruction about equally tried.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

from ogrg_robot.errors import OgrgError

SCENES = ("demo", "random")
BLOCK_KEYS = {"instructions", "repeats", "scene"}


@dataclass(frozen=True)
class Block:
    instructions: tuple[str, ...]
    repeats: int = 1
    scene: str = "demo"


@dataclass(frozen=True)
class Plan:
    name: str
    blocks: tuple[Block, ...]


@dataclass(frozen=True)
class Slot:
    number: int  # 1-based, in the order they run
    block: int  # 0-based
    instruction: str
    repeat: int  # 1-based
    scene: str

    @property
    def key(self) -> str:
        return str(self.number)

    @property
    def seed(self) -> int:
        """The simulated scene's seed: the slot's own, so that a redo or a resume draws the same scene."""
        return self.number


def parse_plan(text: str, where: str) -> Plan:
    """The plan in ``text`` (TOML); an OgrgError names ``where`` and the bad key."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise OgrgError(f"{where} is not valid TOML ({exc})") from exc
    unknown = set(data) - {"name", "block"}
    if unknown:
        raise OgrgError(f"{where}: unknown keys {sorted(unknown)}; a plan has name and [[block]] tables")
    raw_blocks = data.get("block")
    if not isinstance(raw_blocks, list) or not raw_blocks:
        raise OgrgError(f'{where}: no [[block]]: add one with instructions = ["pass the sponge"] and repeats = 5')
    blocks = []
    for i, raw in enumerate(raw_blocks, 1):
        here = f"{where}: block {i}"
        if set(raw) - BLOCK_KEYS:
            raise OgrgError(f"{here}: unknown keys {sorted(set(raw) - BLOCK_KEYS)}; known: {sorted(BLOCK_KEYS)}")
        instructions = raw.get("instructions")
        if (not isinstance(instructions, list) or not instructions
                or not all(isinstance(t, str) and t.strip() for t in instructions)):
            raise OgrgError(f"{here}: instructions must be a list of non-empty strings")
        repeats = raw.get("repeats", 1)
        if not isinstance(repeats, int) or isinstance(repeats, bool) or repeats < 1:
            raise OgrgError(f"{here}: repeats must be a whole number of at least 1, not {repeats!r}")
        scene = raw.get("scene", "demo")
        if scene not in SCENES:
            raise OgrgError(f"{here}: scene must be one of {', '.join(SCENES)}, not {scene!r}")
        blocks.append(Block(tuple(t.strip() for t in instructions), repeats, scene))
    name = data.get("name", "")
    if not isinstance(name, str):
        raise OgrgError(f"{where}: name must be a string")
    return Plan(name or Path(where).stem, tuple(blocks))


def read_plan(path: Path) -> tuple[Plan, str]:
    """The plan and its text (kept in the ledger, so that a resume runs the plan as it was)."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise OgrgError(f"cannot read the plan {path} ({exc.strerror})") from exc
    return parse_plan(text, str(path)), text


def slots(plan: Plan) -> list[Slot]:
    out: list[Slot] = []
    for b, block in enumerate(plan.blocks):
        for repeat in range(1, block.repeats + 1):
            for instruction in block.instructions:
                out.append(Slot(len(out) + 1, b, instruction, repeat, block.scene))
    return out

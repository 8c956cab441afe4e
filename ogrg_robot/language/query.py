"""What an instruction means: a noun, and where the object is (a cell, an extreme or a relation)."""

from __future__ import annotations

from dataclasses import dataclass, field

from ogrg_robot.language.words import GROUPS, ORDINALS
from ogrg_robot.sim import catalog
from ogrg_robot.sim.spec import WORKSPACE_X, WORKSPACE_Y

KINDS = ("attr_cls", "attr_base", "abs", "rel")

Workspace2D = tuple[tuple[float, float], tuple[float, float]]
DEFAULT_WORKSPACE: Workspace2D = (WORKSPACE_X, WORKSPACE_Y)


REL_WORDS = {
    "above": ("above",),
    "below": ("below", "under", "beneath"),
    "left": ("to the left of", "left of", "on the left of"),
    "right": ("to the right of", "right of", "on the right of"),
    "upper_left": ("to the upper left of", "upper left of", "to the top left of"),
    "upper_right": ("to the upper right of", "upper right of", "to the top right of"),
    "lower_left": ("to the lower left of", "lower left of", "to the bottom left of"),
    "lower_right": ("to the lower right of", "lower right of", "to the bottom right of"),
    "nearest": ("nearest to", "closest to", "next to"),
}

EXAMPLE = "pass the mustard bottle below the sponge"


@dataclass(frozen=True)
class Instruction:
    text: str
    kind: str  # one of KINDS
    target: int  # instance id of the named object
    reference: int | None = None  # instance id of the reference object (rel only)


# --- what an instruction means ---------------------------------------------------------------


@dataclass(frozen=True)
class Noun:
    """The attributes an instruction says; None = not said."""

    category: str | None = None
    colour: str | None = None
    shape: str | None = None
    group: str | None = None  # a key of words.GROUPS: a word for several categories ("box", "fruit")

    @property
    def said(self) -> bool:
        return any(v is not None for v in (self.category, self.colour, self.shape, self.group))

    def matches(self, name: str) -> bool:
        obj = catalog.get(name)
        return (
            (self.category is None or obj.category == self.category)
            and (self.group is None or obj.category in GROUPS[self.group])
            and (self.colour is None or obj.colour == self.colour)
            and (self.shape is None or obj.shape == self.shape)
        )

    def text(self) -> str:
        words = [w for w in (self.colour, self.shape, self.category or self.group) if w is not None]
        if self.category is None and self.group is None:
            words.append("object")
        return " ".join(words)


@dataclass(frozen=True)
class Cell:
    """A workspace cell, or a whole row (col None) or column (row None)."""

    row: str | None  # top, middle, bottom
    col: str | None  # left, center, right

    def text(self) -> str:
        if self.col is None:
            return f"in the {self.row} row of the workspace"
        if self.row is None:
            return f"in the {self.col} column of the workspace"
        return f"at the {self.row} {self.col} of the workspace"


@dataclass(frozen=True)
class Extreme:
    side: str  # left, right, top, bottom


@dataclass(frozen=True)
class Relation:
    direction: str  # a key of SECTORS, "nearest", or "farthest" (which only people say)
    reference: Noun

    def text(self) -> str:
        word = {"nearest": "nearest to", "farthest": "farthest from"}.get(self.direction)
        word = word or REL_WORDS[self.direction][0]
        return f"{word} the {self.reference.text()}"


Where = Cell | Extreme | Relation  # what the generator writes and where_scores reads


# --- what only people say (the generator writes none of these) ----------------------------------


@dataclass(frozen=True)
class FromRobot:
    """The candidate nearest to (or farthest from) the robot's base: "closest to me", "the far one"."""

    nearest: bool

    def text(self) -> str:
        return "nearest to the robot" if self.nearest else "farthest from the robot"


@dataclass(frozen=True)
class Ordinal:
    """The rank-th candidate counted from a side: "the second bottle from the left"."""

    side: str  # left, right, top, bottom
    rank: int  # 1 = the extreme one

    def word(self) -> str:
        return next((w for w, r in ORDINALS.items() if r == self.rank), f"number {self.rank}")


@dataclass(frozen=True)
class Superlative:
    """The candidate with the most (or least) of a catalog measure: "the biggest box", "the tallest one"."""

    measure: str  # size (volume), height or length (the longest side seen from above)
    most: bool

    def word(self) -> str:
        return {("size", True): "biggest", ("size", False): "smallest", ("height", True): "tallest",
                ("height", False): "shortest", ("length", True): "longest",
                ("length", False): "least long"}[(self.measure, self.most)]


RefPlace = Cell | Extreme | Ordinal | Superlative | FromRobot  # where a reference of "between" stands


def _place_text(where: RefPlace | None) -> str:
    """A reference's place, said after its noun ("on the right", "nearest to the robot")."""
    if where is None:
        return ""
    if isinstance(where, Extreme):
        return f" at the {where.side}most"
    if isinstance(where, Ordinal):
        return f" {where.word()} from the {where.side}"
    if isinstance(where, Superlative):
        return f" that is {where.word()}"
    return " " + where.text()


@dataclass(frozen=True)
class Between:
    """The candidate between two reference objects: "the cup between the sponge and the apple", "between the
    orange and the pudding box on the right" (a reference placed by ``*_at``), "between the two oranges" (``pair``:
    the two objects its noun names, both references)."""

    first: Noun
    second: Noun
    first_at: RefPlace | None = None
    second_at: RefPlace | None = None
    pair: bool = False

    def text(self) -> str:
        if self.pair:
            return f"between the two {self.first.text()}s"
        return (f"between the {self.first.text()}{_place_text(self.first_at)} "
                f"and the {self.second.text()}{_place_text(self.second_at)}")


@dataclass(frozen=True)
class Middle:
    """The one of three candidates that lies between the other two: "the cup in the middle of the three", "the
    blue cup between the other two"."""

    def text(self) -> str:
        return "in the middle of the three"


Spoken = FromRobot | Ordinal | Superlative | Between | Middle


@dataclass(frozen=True)
class Query:
    noun: Noun
    where: Where | Spoken | None = None
    # Words read and dropped because they do not change the target ("directly", "please"), in order.
    ignored: tuple[str, ...] = field(default=(), compare=False)

    def text(self) -> str:
        """A canonical wording, for messages."""
        if isinstance(self.where, Extreme):
            return f"the {self.where.side}most {self.noun.text()}"
        if isinstance(self.where, Superlative):
            return f"the {self.where.word()} {self.noun.text()}"
        if isinstance(self.where, Ordinal):
            return f"the {self.where.word()} {self.noun.text()} from the {self.where.side}"
        base = f"the {self.noun.text()}"
        return base if self.where is None else f"{base} {self.where.text()}"



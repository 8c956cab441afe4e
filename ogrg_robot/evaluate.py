"""`ogrg eval`: simulated grasp success over seeded protocols, and grounding oIoU per kind.

Grasp protocols (every case is a pure function of the seed and its index, so two methods
evaluated with the same seed see identical scenes and instructions):
- ``paper``: the paper's grasp table. Three identical instances of one catalog object are
  dropped at random among distractors and a spatial instruction names one of them; one
  attempt per case. Settings: 4-object absolute, 7-object absolute, 7-object relative, each
  on seen (training) and unseen (held-out) backgrounds; the cases are split evenly.
- ``mixed``: random scenes of 4 to 7 objects with duplicates and every instruction kind.
A grasp counts only when the named instance is lifted.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ogrg_robot.errors import OgrgError

if TYPE_CHECKING:
    from ogrg_robot.hardware import RGBDFrame
    from ogrg_robot.language import Instruction
    from ogrg_robot.loop import Services
    from ogrg_robot.perception import Grounder, SceneObject
    from ogrg_robot.rig import Rig, RigConfig
    from ogrg_robot.sim.randomize import Factors
    from ogrg_robot.sim.rig import SimRig
    from ogrg_robot.sim.spec import SceneSpec

    MakeServices = Callable[[Rig], Services]

PAPER_SETTINGS = (  # (background set, number of objects, instruction kind)
    ("seen", 4, "abs"), ("seen", 7, "abs"), ("seen", 7, "rel"),
    ("unseen", 4, "abs"), ("unseen", 7, "abs"), ("unseen", 7, "rel"),
)


@dataclass(frozen=True)
class Case:
    index: int
    setting: str  # e.g. "seen/4-obj/abs"
    spec: SceneSpec
    kind: str


@dataclass
class CaseResult:
    setting: str
    instruction: str
    grounding_correct: bool | None
    grasp_success: bool
    failure_reason: str | None


@dataclass
class GraspReport:
    protocol: str
    method: str
    results: list[CaseResult] = field(default_factory=list)

    def rates(self) -> dict[str, dict[str, float]]:
        table: dict[str, dict[str, float]] = {}
        for setting in dict.fromkeys(r.setting for r in self.results):
            rows = [r for r in self.results if r.setting == setting]
            table[setting] = {"n": len(rows),
                              "grasp_success": 100.0 * float(np.mean([r.grasp_success for r in rows])),
                              "grounding": 100.0 * float(np.mean([bool(r.grounding_correct) for r in rows]))}
        return table

    def to_json(self) -> str:
        # Each case's outcome and failure reason too, so a reader can count why cases failed.
        cases = [{"setting": r.setting, "instruction": r.instruction, "grounded": r.grounding_correct,
                  "lifted": r.grasp_success, "failure": r.failure_reason} for r in self.results]
        return json.dumps({"protocol": self.protocol, "method": self.method, "settings": self.rates(),
                           "overall_grasp_success": self.overall(), "overall_grounding": self.overall_grounding(),
                           "cases": cases}, indent=2)

    def failures(self) -> list[tuple[str, int, int]]:
        """(failure kind, cases grounded right, cases on the wrong object) of the cases not lifted, most first."""
        counts: dict[str, list[int]] = {}
        for r in self.results:
            if not r.grasp_success:
                counts.setdefault(failure_kind(r.failure_reason), [0, 0])[0 if r.grounding_correct else 1] += 1
        return sorted(((kind, right, wrong) for kind, (right, wrong) in counts.items()), key=lambda f: -f[1] - f[2])

    def overall(self) -> float:
        return 100.0 * float(np.mean([r.grasp_success for r in self.results])) if self.results else 0.0

    def overall_grounding(self) -> float:
        return 100.0 * float(np.mean([bool(r.grounding_correct) for r in self.results])) if self.results else 0.0

    def table(self) -> str:
        lines = [f"{'setting':<22}{'n':>6}{'grounding %':>14}{'grasp success %':>18}"]
        for setting, row in self.rates().items():
            lines.append(f"{setting:<22}{row['n']:>6}{row['grounding']:>14.2f}{row['grasp_success']:>18.2f}")
        lines.append(f"{'all':<22}{len(self.results):>6}{self.overall_grounding():>14.2f}{self.overall():>18.2f}")
        return "\n".join(lines)


def failure_kind(reason: str | None) -> str:
    """A failure reason without its numbers, so that like failures count together."""
    if not reason:
        return "the named object was not lifted"
    if "blocked (collision)" in reason:  # the simulated arm's two messages: which move it was
        move = re.search(r"of '([^']+)'", reason)
        return f"the arm was blocked in '{move.group(1)}'" if move else "the arm was blocked"
    return re.sub(r"\d+(\.\d+)?", "#", reason)


UNSEEN_BACKGROUNDS = ("seeds", "families")  # `ogrg eval --unseen-backgrounds`: see paper_case


def paper_case(index: int, seed: int, unseen_backgrounds: str = "seeds") -> Case:
    """Case ``index`` of the paper protocol: a pure function of (seed, index, unseen_backgrounds).

    ``unseen_backgrounds``: where the unseen cells' tables come from: "seeds" (HELDOUT_BACKGROUNDS, other seeds of
    the training families) or "families" (HELDOUT_FAMILY_BACKGROUNDS, families training never draws). Only the
    table differs between the two: the objects, their layout and the instruction are the same.
    """
    from ogrg_robot.sim import scenes
    from ogrg_robot.sim.catalog import CATALOG
    from ogrg_robot.sim.textures import HELDOUT_BACKGROUNDS, HELDOUT_FAMILY_BACKGROUNDS, TRAIN_BACKGROUNDS

    check_unseen_backgrounds(unseen_backgrounds)
    background_set, n_objects, kind = PAPER_SETTINGS[index % len(PAPER_SETTINGS)]
    rng = np.random.default_rng([seed, index])
    pool = TRAIN_BACKGROUNDS if background_set == "seen" else HELDOUT_BACKGROUNDS
    name = CATALOG[(index // len(PAPER_SETTINGS)) % len(CATALOG)].name
    background = int(rng.choice(list(pool)))  # drawn either way, so that the layout drawn after it stays the same
    if background_set == "unseen" and unseen_backgrounds == "families":
        background = int(np.random.default_rng([seed, index, 2]).choice(list(HELDOUT_FAMILY_BACKGROUNDS)))
    spec = scenes.grasp_eval_scene(rng, name, n_objects, background)
    return Case(index, f"{background_set}/{n_objects}-obj/{kind}", spec, kind)


def check_unseen_backgrounds(unseen_backgrounds: str) -> None:
    if unseen_backgrounds not in UNSEEN_BACKGROUNDS:
        raise OgrgError(f"--unseen-backgrounds '{unseen_backgrounds}': choose {' or '.join(UNSEEN_BACKGROUNDS)}")


def paper_cases(cases: int, seed: int, unseen_backgrounds: str = "seeds") -> list[Case]:
    return [paper_case(index, seed, unseen_backgrounds) for index in range(cases)]


def mixed_cases(cases: int, seed: int) -> list[Case]:
    from ogrg_robot.sim import scenes
    from ogrg_robot.sim.collect import KINDS

    out = []
    for index in range(cases):
        rng = np.random.default_rng([seed, index])
        spec = scenes.random_scene(rng, n_objects=int(rng.integers(4, 8)), duplicates=True)
        kind = KINDS[index % len(KINDS)]
        out.append(Case(index, f"mixed/{kind}", spec, kind))
    return out


def eval_grasp(make_services: MakeServices, protocol: str = "paper", cases: int = 1600, seed: int = 0,
               progress: bool = True, workers: int = 1, rig_config: RigConfig | None = None,
               domain: str = "clean", factors: Factors | None = None,
               unseen_backgrounds: str = "seeds") -> GraspReport:
    """Run every case once on a simulated rig; ``make_services(rig)`` builds the loop's services.

    ``rig_config``: a simulated rig's file (its camera, for instance); default the built-in simulated rig.
    ``domain``: "clean" (the rig's camera) or a set of ``sim.randomize.RANGES`` ("shifted": each case's
    camera pose, lens, light and noise drawn beyond the training ranges, seeded by the case); ``factors``:
    which of them vary (the others keep the training camera's, at a D435's 640x480). ``unseen_backgrounds``: the
    paper protocol's unseen tables, "seeds" or "families" (see ``paper_case``).

    ``workers`` > 1 runs the cases in that many processes, one rig each (``make_services`` must then
    pickle, e.g. a functools.partial of a module-level function). They run the same cases; with a network
    a few can end differently, as its float sums change with the thread count (each worker gets its share).
    """
    from tqdm import tqdm

    if protocol not in ("paper", "mixed"):
        raise OgrgError(f"unknown protocol '{protocol}'; choose paper or mixed")
    if workers < 1:
        raise OgrgError(f"--workers {workers}: give 1 or more worker processes")
    if domain != "clean":
        from ogrg_robot.sim.randomize import RANGES

        if domain not in RANGES:
            raise OgrgError(f"unknown --domain '{domain}'; choose clean, {', '.join(RANGES)}")
    if unseen_backgrounds != "seeds" and protocol != "paper":  # (paper_case checks the name)
        raise OgrgError(f"--unseen-backgrounds {unseen_backgrounds} is for the paper protocol (the {protocol} "
                        "protocol has no unseen cells)")
    all_cases = paper_cases(cases, seed, unseen_backgrounds) if protocol == "paper" else mixed_cases(cases, seed)
    bar = tqdm(total=len(all_cases), desc=f"eval {protocol}", unit="case", disable=not progress)
    by_index: dict[int, CaseResult] = {}
    if workers == 1 or len(all_cases) <= 10:
        rig = open_eval_rig(rig_config)
        try:
            method, by_index = run_cases(seed, all_cases, rig, make_services(rig), on_case=lambda: bar.update(1),
                                          domain=domain, factors=factors)
        finally:
            rig.close()
    else:
        import multiprocessing

        chunks = [all_cases[i : i + 10] for i in range(0, len(all_cases), 10)]
        init_args = (make_services, seed, workers, rig_config, domain, factors)
        with multiprocessing.get_context("spawn").Pool(workers, _init_case_worker, init_args) as pool:
            for chunk, (method, done) in zip(chunks, pool.imap(_run_chunk_in_worker, chunks)):
                by_index.update(done)
                bar.update(len(chunk))
    bar.close()
    report = GraspReport(protocol, method)
    report.results = [by_index[i] for i in sorted(by_index)]  # case order, however many workers ran them
    return report


def open_eval_rig(config: RigConfig | None = None) -> SimRig:
    """The simulated rig the grasp protocols run on: ``config``'s (a simulated rig), else the built-in one."""
    from ogrg_robot.rig import open_rig, sim_config
    from ogrg_robot.sim.rig import SimRig

    config = config or sim_config()
    if config.is_real:
        raise OgrgError(f"the grasp protocols run in simulation; rig '{config.name}' is a real rig: "
                        "give a simulated rig's file (driver = \"sim\") or --rig sim")
    rig = open_rig(config)
    assert isinstance(rig, SimRig)  # a rig that is not real is the simulated rig's driver
    return rig


def run_cases(seed: int, cases: list[Case], rig: SimRig, services: Services,
               on_case: Callable[[], object] = lambda: None, domain: str = "clean",
               factors: Factors | None = None) -> tuple[str, dict[int, CaseResult]]:
    """(method name, {case index: result}) for ``cases`` on ``rig`` (skipped ones are left out); ``domain``,
    ``factors``: as ``eval_grasp``'s."""
    from ogrg_robot.grounders.oracle import TargetHidden
    from ogrg_robot.loop import TrialAborted, method_name, run_trial
    from ogrg_robot.rig import PANDA_HOME_Q

    world = rig.world
    results: dict[int, CaseResult] = {}
    for case in cases:
        on_case()
        rig.gripper.open()
        drawn = None
        spec = case.spec
        if domain != "clean":
            from ogrg_robot.sim.randomize import RANGES, Factors, sample_domain

            drawn = sample_domain((seed, case.index), RANGES[domain], factors or Factors(), size=(640, 480))
            if drawn.looks is not None:  # the object factors (--vary meshes, ...): restyled before it is built
                spec = drawn.looks.restyle(spec)
        world.start_case(spec, np.asarray(PANDA_HOME_Q))  # the same scene, whatever the last case left
        if drawn is not None:
            from ogrg_robot.sim.camera import SimCamera
            from ogrg_robot.sim.randomize import apply_domain

            assert isinstance(rig.camera, SimCamera)  # a simulated rig's camera
            apply_domain(rig.camera, drawn)
            if drawn.clutter:
                world.add_clutter(drawn.clutter)
        rng = np.random.default_rng([seed, case.index, 1])
        instruction = _instruction_for(case, rig.truth.objects(), rng)
        if instruction is None:
            continue  # no unique description of this kind exists after the drop: not a valid case
        try:
            outcome = run_trial(rig, services, instruction.text, until_verify=True)
        except TrialAborted as exc:  # the simulated arm was blocked: a failed attempt, not a crash
            results[case.index] = CaseResult(case.setting, instruction.text, exc.outcome.grounding_correct,
                                             False, str(exc))
            continue
        except TargetHidden as exc:  # the oracle's target hidden from this case's camera: a failed case, not a crash
            results[case.index] = CaseResult(case.setting, instruction.text, False, False, str(exc))
            continue
        results[case.index] = CaseResult(case.setting, instruction.text, outcome.grounding_correct,
                                         bool(outcome.grasp_success), outcome.failure_reason)
    return method_name(services), results


@dataclass
class _CaseWorker:
    """A worker process's seed, rig and services, built once."""

    seed: int
    rig: SimRig
    services: Services
    domain: str
    factors: Factors | None


_worker: list[_CaseWorker] = []  # this process's, when it is a worker


def _init_case_worker(make_services: MakeServices, seed: int, workers: int, rig_config: RigConfig | None,
                      domain: str, factors: Factors | None) -> None:
    import os

    import torch

    torch.set_num_threads(max(1, (os.cpu_count() or 1) // workers))  # the workers share the cores
    rig = open_eval_rig(rig_config)
    _worker.append(_CaseWorker(seed, rig, make_services(rig), domain, factors))


def _run_chunk_in_worker(cases: list[Case]) -> tuple[str, dict[int, CaseResult]]:
    w = _worker[0]
    return run_cases(w.seed, cases, w.rig, w.services, domain=w.domain, factors=w.factors)


def _instruction_for(case: Case, objects: list[SceneObject], rng: np.random.Generator) -> Instruction | None:
    from ogrg_robot import language

    if case.setting.startswith("mixed"):
        return language.generate(objects, rng, kind=case.kind)
    # Paper protocol: name one of the three identical instances.
    names = [o.name for o in case.spec.objects]
    repeated = max(set(names), key=names.count)
    targets = [o.instance_id for o in objects if o.name == repeated]
    if targets:
        for target in rng.permutation(targets):
            ins = language.describe(objects, int(target), case.kind, rng)
            if ins is not None:
                return ins
    return None


KIND_COLUMNS = (("abs", "Abs"), ("rel", "Rel"), ("attr_cls", "Attr-cls"), ("attr_base", "Attr-base"))


def load_scene_frame(path: Path) -> tuple[RGBDFrame, Any]:
    """The RGB-D frame of a collected scene (no segmentation: a model must not see it) and its data."""
    from ogrg_robot.hardware import CameraIntrinsics, RGBDFrame

    data = np.load(path)
    K = data["K"]
    h, w = data["depth"].shape
    intrinsics = CameraIntrinsics(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), w, h)
    frame = RGBDFrame(rgb=data["rgb"], depth=data["depth"], intrinsics=intrinsics,
                      T_base_camera=data["T_base_camera"], timestamp=0.0)
    return frame, data


@dataclass
class GroundingScores:
    oiou: dict[str, float]  # per kind and "Avg": sum of intersections / sum of unions, in %
    named: dict[str, float]  # per kind: % of instructions whose mask mostly covers the named object

    def to_json(self) -> str:
        return json.dumps({"oIoU": self.oiou, "named": self.named}, indent=2)


def eval_grounding(grounder: Grounder, scene_dir: Path, progress: bool = True) -> GroundingScores:
    """oIoU per instruction kind and their average (the paper's metric), and how often the named object is picked.

    oIoU counts a wrong pick twice (its pixels join the union and the target's are missed), so
    the named-object rate says how much of a low oIoU is picking the wrong object.
    """
    from tqdm import tqdm

    from ogrg_robot.loop import predicted_instance

    files = sorted(Path(scene_dir).glob("scene_*.npz"))
    if not files:
        raise OgrgError(f"no collected scenes in {scene_dir}: run `ogrg collect --out {scene_dir}` first")
    inter = {k: 0 for k, _ in KIND_COLUMNS}
    union = {k: 0 for k, _ in KIND_COLUMNS}
    named = {k: [0, 0] for k, _ in KIND_COLUMNS}
    for path in tqdm(files, desc="eval grounding", unit="scene", disable=not progress):
        frame, data = load_scene_frame(path)
        for ins in json.loads(str(data["instructions"])):
            truth = data["segmentation"] == ins["target"]
            grounding = grounder.ground(frame, ins["text"])
            pred = grounding.mask
            inter[ins["kind"]] += int(np.logical_and(truth, pred).sum())
            union[ins["kind"]] += int(np.logical_or(truth, pred).sum())
            named[ins["kind"]][0] += predicted_instance(grounding, data["segmentation"]) == ins["target"]
            named[ins["kind"]][1] += 1
    scores = {label: 100.0 * inter[k] / union[k] for k, label in KIND_COLUMNS if union[k] > 0}
    scores["Avg"] = float(np.mean(list(scores.values()))) if scores else 0.0
    rates = {label: 100.0 * named[k][0] / named[k][1] for k, label in KIND_COLUMNS if named[k][1] > 0}
    return GroundingScores(scores, rates)


def grounding_table(rows: dict[str, dict[str, float]]) -> str:
    """The paper's grounding table: one row per method, oIoU per kind and the average."""
    cols = [label for _, label in KIND_COLUMNS] + ["Avg"]
    lines = [f"{'method':<24}" + "".join(f"{c:>11}" for c in cols)]
    for method, scores in rows.items():
        lines.append(f"{method:<24}" + "".join(f"{scores.get(c, float('nan')):>11.2f}" for c in cols))
    return "\n".join(lines)


# --- the held-out phrasing set (#19): instructions written as people talk ------------------------

PHRASINGS = Path(__file__).parent / "data" / "phrasings.json"


@dataclass(frozen=True)
class Phrasing:
    """One instruction of the phrasing set on its scene; ``target``: its index among the scene's objects."""

    index: int
    scene: str
    family: str
    text: str
    spec: SceneSpec
    target: int


def phrasing_spec(scene: dict) -> SceneSpec:
    """A phrasing-set scene's objects where they were placed (its ``made_by`` says how they were drawn)."""
    from ogrg_robot.sim.spec import PlacedObject, SceneSpec

    objects = tuple(PlacedObject(o["name"], o["x"], o["y"], o["yaw"]) for o in scene["objects"])
    return SceneSpec(objects, background=int(scene.get("background", 0)), tags={"generator": "phrasings"})


def phrasing_cases(path: Path = PHRASINGS, limit: int | None = None) -> list[Phrasing]:
    """The set's instructions in file order (the first ``limit``), each target resolved by ``ogrg_robot.reference``
    (never by the language package the grounders use)."""
    from ogrg_robot import reference

    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise OgrgError(f"cannot read the phrasing set {path}: {exc}; give a file like {PHRASINGS}") from exc
    out: list[Phrasing] = []
    for scene in data["scenes"]:
        spec = phrasing_spec(scene)
        placed = [reference.Placed(o.name, o.x, o.y) for o in spec.objects]
        for ins in scene["instructions"]:
            t = ins["target"]
            try:
                target = reference.target_index(placed, t["name"], t.get("side"), t.get("rank"), t.get("sector"),
                                                t.get("of"))
            except reference.Unclear as exc:
                raise OgrgError(f"phrasing set {path}, scene {scene['id']}: the target of '{ins['text']}' is "
                                f"unclear ({exc}); describe it by side and rank or by a sector") from exc
            out.append(Phrasing(len(out), scene["id"], ins["family"], ins["text"], spec, target))
    return out[:limit] if limit else out


def eval_phrasings(make_services: MakeServices, path: Path = PHRASINGS, cases: int | None = None,
                   progress: bool = True, workers: int = 1, rig_config: RigConfig | None = None) -> GraspReport:
    """Each instruction of the phrasing set once on its scene: grounded (the mask covers the intended object most)
    and grasped (the intended object lifted), per phrasing family. A refused instruction is neither; its reason is
    kept. ``workers``, ``rig_config``: as ``eval_grasp``'s."""
    from tqdm import tqdm

    if workers < 1:
        raise OgrgError(f"--workers {workers}: give 1 or more worker processes")
    all_cases = phrasing_cases(path, cases)
    bar = tqdm(total=len(all_cases), desc="eval phrasings", unit="case", disable=not progress)
    by_index: dict[int, CaseResult] = {}
    if workers == 1 or len(all_cases) <= 10:
        rig = open_eval_rig(rig_config)
        try:
            method, by_index = _run_phrasings(all_cases, rig, make_services(rig), on_case=lambda: bar.update(1))
        finally:
            rig.close()
    else:
        import multiprocessing

        chunks = [all_cases[i : i + 10] for i in range(0, len(all_cases), 10)]
        init_args = (make_services, 0, workers, rig_config, "clean", None)
        with multiprocessing.get_context("spawn").Pool(workers, _init_case_worker, init_args) as pool:
            for chunk, (method, done) in zip(chunks, pool.imap(_run_phrasing_chunk_in_worker, chunks)):
                by_index.update(done)
                bar.update(len(chunk))
    bar.close()
    report = GraspReport("phrasings", method)
    report.results = [by_index[i] for i in sorted(by_index)]
    return report


def _run_phrasing_chunk_in_worker(cases: list[Phrasing]) -> tuple[str, dict[int, CaseResult]]:
    w = _worker[0]
    return _run_phrasings(cases, w.rig, w.services)


def _run_phrasings(cases: list[Phrasing], rig: SimRig, services: Services,
                   on_case: Callable[[], object] = lambda: None) -> tuple[str, dict[int, CaseResult]]:
    """(method name, {case index: result}): each phrasing's trial, scored against its intended object."""
    import dataclasses

    from ogrg_robot.loop import PhaseEvent, TrialAborted, method_name, run_trial
    from ogrg_robot.rig import PANDA_HOME_Q

    grounded: list[int | None] = []

    def note(event: PhaseEvent) -> None:  # ground's end names the instance the mask covers most
        if event.phase == "ground" and event.elapsed_s is not None:
            grounded.append(event.target)

    inner = services.on_phase

    def listen(event: PhaseEvent) -> None:
        note(event)
        if inner is not None:
            inner(event)

    listening = dataclasses.replace(services, on_phase=listen)
    results: dict[int, CaseResult] = {}
    for case in cases:
        on_case()
        rig.gripper.open()
        ids = rig.world.start_case(case.spec, np.asarray(PANDA_HOME_Q))
        target = ids[case.target]
        grounded.clear()
        reason: str | None
        try:
            # Scored against the set's own target (its reference definition), not the parser's reading of the truth.
            reason = run_trial(rig, listening, case.text, until_verify=True, expected_target=target).failure_reason
        except TrialAborted as exc:  # the simulated arm was blocked: a failed attempt
            reason = str(exc)
        except OgrgError as exc:  # refused: the instruction was not read, or the scene's truth disagrees
            reason = f"refused: {exc}"
        assert rig.truth is not None  # a simulated rig
        picked = grounded[-1] if grounded else None
        lifted = target in rig.truth.lifted()
        if picked is not None and picked != target:
            reason = f"wrong object ({reason})" if reason else "wrong object"
        elif not lifted and reason is None:
            reason = "not lifted"
        results[case.index] = CaseResult(case.family, case.text, picked == target, lifted, reason)
    return method_name(services), results

"""`ogrg collect`: simulated visual-language-grasp triplets for RGA training and evaluation."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ogrg_robot.errors import OgrgError


def collect(
    out: Annotated[Path, typer.Option("--out", help="Folder for scene_NNNNNN.npz files (resumable: existing ones "
                                                    "are kept).")],
    scenes: Annotated[int, typer.Option(help="Number of scenes in the whole data set (all shards).")] = 1000,
    seed: Annotated[int, typer.Option(help="Data set seed; a scene is a pure function of (seed, index).")] = 0,
    grasps_per_scene: Annotated[int, typer.Option(help="Executed grasp attempts per scene (single-pixel "
                                                       "labels).")] = 4,
    backgrounds: Annotated[str, typer.Option(
        help="The tables' textures: train (what training draws), heldout (other seeds of the training families) "
             "or heldout-families (texture families training never draws: test scenes for unseen backgrounds; "
             "ogrg_robot/sim/textures.py).")] = "train",
    workers: Annotated[int, typer.Option(help="Worker processes.")] = 1,
    shard: Annotated[str, typer.Option(help="i/n: collect only scenes with index % n == i.")] = "0/1",
    instructions_per_kind: Annotated[int, typer.Option(
        help="Instructions generated per kind (abs, rel, attr_cls, attr_base) per scene.")] = 1,
    protocol_share: Annotated[float, typer.Option(
        help="Share of scenes laid out as the grasp protocol: three identical instances among distractors.")] = 0.0,
    repeated_target_share: Annotated[float, typer.Option(
        help="Share of spatial instructions that name one of a repeated object's instances where the scene has "
             "one (0: whichever object the generator picks, with no extra random draw).")] = 0.8,
    domain: Annotated[str, typer.Option(
        help="clean (the look-down training camera), training (each scene's camera pose, lens, light and noise "
             "drawn from the training ranges of ogrg_robot/sim/randomize.py; frames stored re-drawn as the "
             "canonical view) or shifted (drawn beyond them: test scenes for `ogrg eval --protocol grounding`; "
             "`ogrg train` refuses them).")] = "clean",
    objects: Annotated[str, typer.Option(
        help="The objects' look, drawn per scene (ranges in ogrg_robot/sim/randomize.py): none (the catalog "
             "primitives), all, or names from meshes, colour-jitter, scale, object-textures, table-texture "
             "(comma-separated).")] = "none",
    paraphrases: Annotated[bool, typer.Option(
        "--paraphrases", help="Say each generated instruction as people would (other verbs, politeness, word "
                              "order, nouns and relation words; ogrg_robot/language/paraphrase.py), each checked "
                              "to mean the same; off: the generator's own templates.")] = False,
) -> None:
    """Collect simulated visual-language-grasp triplets for RGA training and evaluation."""
    from ogrg_robot.sim.collect import CollectConfig, object_factors, parse_shard
    from ogrg_robot.sim.collect import collect as run_collect

    if domain not in ("clean", "training", "shifted"):
        raise OgrgError(f"--domain takes clean, training or shifted, got '{domain}'")
    check_backgrounds(backgrounds, objects)
    for name, share in (("protocol-share", protocol_share), ("repeated-target-share", repeated_target_share)):
        if not 0.0 <= share <= 1.0:
            raise OgrgError(f"--{name} is a fraction from 0 to 1, got {share}")
    object_factors(objects)  # a bad name fails here, before any worker starts
    config = CollectConfig(out_dir=out, scenes=scenes, seed=seed, grasps_per_scene=grasps_per_scene,
                           backgrounds=backgrounds, workers=workers, shard=parse_shard(shard),
                           instructions_per_kind=instructions_per_kind, protocol_share=protocol_share,
                           repeated_target_share=repeated_target_share, domain=domain,
                           objects=objects, paraphrases=paraphrases)
    written = run_collect(config)
    typer.echo(f"wrote {written} scenes to {out}")


def check_backgrounds(backgrounds: str, objects: str) -> None:
    """--backgrounds names a pool, and a held-out one is not then replaced by the object randomizer's tables."""
    from ogrg_robot.sim.collect import object_factors
    from ogrg_robot.sim.textures import BACKGROUND_POOLS

    if backgrounds not in BACKGROUND_POOLS:
        raise OgrgError(f"--backgrounds takes {', '.join(BACKGROUND_POOLS)}, got '{backgrounds}'")
    if backgrounds != "train" and "table_texture" in object_factors(objects):
        raise OgrgError(f"--backgrounds {backgrounds} with --objects {objects}: the table-texture factor puts a "
                        "training table on every scene; leave table-texture out of --objects")

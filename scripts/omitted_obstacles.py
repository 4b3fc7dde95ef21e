#!/usr/bin/python3
"""#36's case on real frames: obstacles the strokes left out. Drivable strokes as usual; obstacle
strokes only in the top TOP of the frame (the eval-kit's make_strokes.py on the truth with the
obstacle below that row removed), so the bushes, trunks and furniture below are never stroked.
Scored: that never-stroked obstacle, on a later frame of the drive where the scene has more than
one (the dirt track's fifth, the floor's third), else the stroked frame's own unstroked pixels. Printed per scene and seed: the share of it
labelled drivable by the head alone (every pixel a class, `--untaught-novelty inf`) and with
untaught at the model's calibrated threshold, and the share of the drivable ground untaught.
With --second-round, the operator's next round instead: `terrain_nav suggest` on the stroked frame
without its strokes (novelty and doubt alone) and with them (kinds no stroke touched, too), the
share of the left-out obstacle inside the five boxes, and, with half the first round's budget
painted inside them (the truth there taken as the operator's answer, as the yardstick's two
rounds do), the share of the left-out obstacle still labelled drivable, and of the drivable ground
labelled drivable.
Results: docs/classifier.md, "Obstacles the strokes left out" and "Unpainted kinds".

    ./target/release/terrain_nav truth data/real_terrain --out /tmp/truth
    scripts/omitted_obstacles.py --truth /tmp/truth --eval-kit ../shared/eval-kit [--second-round]
"""
import argparse
import os
import re
import subprocess
import sys
import tempfile

import numpy as np
from PIL import Image

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# (scene folder, stroked frame, scored frame or None: the stroked frame's unstroked pixels)
SCENES = [
    ("orfd_dirt_track", "1623721491895", "1623721492290"),
    ("wvn_trail", "mountain_bike_trail", None),
    ("wvn_street", "bahnhofstrasse", None),
    ("wvn_campus", "mpi_outdoor", None),
    ("pcl_floor", "frame_20121214T142255.814212", "frame_20121214T142256.332395"),
]


def run(cmd):
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr.strip()}")
    return done.stdout


def boxes_of(suggest_stdout, shape):
    """The union of the boxes `terrain_nav suggest` printed, as a mask."""
    inside = np.zeros(shape, bool)
    for x0, y0, x1, y1 in re.findall(r"box \((\d+), (\d+)\)-\((\d+), (\d+)\)", suggest_stdout):
        inside[int(y0):int(y1), int(x0):int(x1)] = True
    return inside


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--truth", required=True, help="class-id masks by `terrain_nav truth` (SCENE/FRAME.png)")
    ap.add_argument("--eval-kit", required=True)
    ap.add_argument("--frames", default=os.path.join(ROOT, "data/real_terrain"))
    ap.add_argument("--terrain-nav", default=os.path.join(ROOT, "target/release/terrain_nav"))
    ap.add_argument("--top", type=float, default=0.3, help="obstacle strokes only above this share of the height")
    ap.add_argument("--budget", type=float, default=0.01, help="drivable budget; the obstacle gets half of it")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--second-round", action="store_true", help="score the operator's second round instead (above)")
    a = ap.parse_args()
    strokes_py = os.path.join(a.eval_kit, "make_strokes.py")
    needed = [strokes_py, a.terrain_nav] + [os.path.join(a.truth, sc, f + ".png") for sc, f, _ in SCENES]
    missing = [p for p in needed if not os.path.exists(p)]
    if missing:
        sys.exit(f"missing (see the commands at the top of {__file__}): {', '.join(missing)}")
    if a.second_round:
        print("scene seed  boxed: without strokes  with  | drivable after round two: without  with"
              "  | drivable ground labelled drivable: without  with")
    else:
        print("scene seed  drivable: head alone  with untaught  | drivable ground untaught")
    for scene, stroked, scored in SCENES:
        img = os.path.join(a.frames, scene, stroked + ".png")
        truth = np.array(Image.open(os.path.join(a.truth, scene, stroked + ".png")))
        h = truth.shape[0]
        cut = int(a.top * h)
        for seed in [int(s) for s in a.seeds.split(",")]:
            with tempfile.TemporaryDirectory() as d:
                drivable_only, obstacle_top = truth.copy(), truth.copy()
                drivable_only[truth == 2] = 0
                obstacle_top[truth == 1] = 0
                obstacle_top[cut:, :] = 0
                Image.fromarray(drivable_only).save(f"{d}/gd.png")
                Image.fromarray(obstacle_top).save(f"{d}/go.png")
                common = ["--gt-drivable", "1", "--gt-obstacle", "2", "--seed", str(seed)]
                run([sys.executable, strokes_py, "--gt", f"{d}/gd.png", "--budget", str(a.budget), "--split", "1.0",
                     "--out", f"{d}/sd.png"] + common)
                run([sys.executable, strokes_py, "--gt", f"{d}/go.png", "--budget", str(a.budget / 2), "--split", "0.0",
                     "--out", f"{d}/so.png"] + common)
                strokes = np.maximum(np.array(Image.open(f"{d}/sd.png")), np.array(Image.open(f"{d}/so.png")))
                Image.fromarray(strokes.astype(np.uint8)).save(f"{d}/strokes.png")
                run([a.terrain_nav, "train", "--image", img, "--strokes", f"{d}/strokes.png", "--out",
                     f"{d}/model.json", "--no-self-check"])
                target = scored or stroked
                target_img = os.path.join(a.frames, scene, target + ".png")
                t = np.array(Image.open(os.path.join(a.truth, scene, target + ".png")))
                omitted = t == 2
                omitted[: int(a.top * t.shape[0]), :] = False
                if scored is None:
                    omitted &= strokes == 0
                classify = lambda model, name, extra=(): run(
                    [a.terrain_nav, "classify", "--model", model, "--image", target_img, "--out-dir", f"{d}/{name}",
                     "--device", "cpu"] + list(extra))
                if a.second_round:
                    boxed, after = [], []
                    for name, extra in [("plain", []), ("kinds", ["--strokes", f"{d}/strokes.png"])]:
                        listed = run([a.terrain_nav, "suggest", "--model", f"{d}/model.json", "--image", img, "--out-dir",
                                      f"{d}/{name}", "--device", "cpu"] + extra)
                        inside = boxes_of(listed, truth.shape)
                        lost = (truth == 2) & (strokes == 0)
                        lost[:cut, :] = False
                        boxed.append((inside & lost).sum() / max(1, lost.sum()))
                        answer = np.where(inside, truth, 0).astype(np.uint8)
                        drv, obs = (answer == 1).sum(), (answer == 2).sum()
                        if drv + obs == 0:
                            answer, split = truth, 0.5
                        else:
                            split = drv / (drv + obs)
                        Image.fromarray(answer).save(f"{d}/answer.png")
                        run([sys.executable, strokes_py, "--gt", f"{d}/answer.png", "--budget", str(a.budget * 0.75),
                             "--split", str(split), "--out", f"{d}/s2.png", "--gt-drivable", "1", "--gt-obstacle", "2",
                             "--seed", str(seed + 1000)])
                        both = np.where(strokes != 0, strokes, np.array(Image.open(f"{d}/s2.png"))).astype(np.uint8)
                        Image.fromarray(both).save(f"{d}/both.png")
                        run([a.terrain_nav, "train", "--image", img, "--strokes", f"{d}/both.png", "--out",
                             f"{d}/model2.json", "--no-self-check"])
                        classify(f"{d}/model2.json", f"{name}2")
                        labels = np.array(Image.open(f"{d}/{name}2/{target}_labels.png"))
                        scored_here = omitted & (both == 0) if scored is None else omitted
                        after.append(((labels[scored_here] == 1).mean(), (labels[t == 1] == 1).mean()))
                    print(f"{scene:16} {seed}  {boxed[0]:.2f}  {boxed[1]:.2f}  |  {after[0][0]:.2f}  {after[1][0]:.2f}"
                          f"  |  {after[0][1]:.2f}  {after[1][1]:.2f}", flush=True)
                    continue
                out = []
                for name, extra in [("all", ["--untaught-novelty", "inf"]), ("gated", [])]:
                    classify(f"{d}/model.json", name, extra)
                    out.append(np.array(Image.open(f"{d}/{name}/{target}_labels.png")))
                all_, gated = out
                print(f"{scene:16} {seed}  {(all_[omitted] == 1).mean():.2f}  {(gated[omitted] == 1).mean():.2f}  |  "
                      f"{(gated[t == 1] == 255).mean():.2f}", flush=True)


if __name__ == "__main__":
    main()

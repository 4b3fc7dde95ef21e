#!/usr/bin/python3
"""Where the one process's CPU goes, by stage and by kind of work, from a whole-machine perf
profile taken while replay_bench plays a bag (docs/benchmarks.md, "Where the CPU goes"):

    ./target/release/replay_bench --bag data/generated/hd20.bag --rates 1.5 --graphs process \
        --backbone efficientnet-lite0/2 --runs 1 > bench.log &
    until grep -q "playing the bag" bench.log; do sleep 1; done; sleep 1
    perf record -a -F 499 -o hd.data -- sleep 10
    perf script -i hd.data -F comm,tid,ip,sym,dso | scripts/perf_stages.py --seconds 10 --rate-hz 15 --cores 2

A stage is told by its thread: the in-process bus names each subscription's worker after its
topic ("sub /stereo/right/...", truncated to 15 characters by the kernel) and the classifier's
pool "classifier-<n>". The left image's worker runs the classifier's callback, and the pair's
matching when the left image completes a pair: OpenCV there counts as stereo.
"""
import argparse
import collections
import re
import sys

# (thread name, stage); the first match wins. The left image's thread is split by library below.
STAGES = [
    (r"^swapper$", "idle"),
    (r"^classifier-", "terrain_classifier"),
    (r"^sub /stereo/rig", "terrain_stereo"),
    (r"^sub /stereo/lef", "terrain_classifier"),
    (r"^sub /stereo/poi", "stereo_ground + stereo_monitor"),
    (r"^sub /stereo_gro|^sub /terrain_cl", "terrain_costmap"),
    (r"^sub /terrain_co", "terrain_planner"),
    (r"^terrain_percept", "the process's own threads (ROS bridging)"),
    (r"^(play|record)$", "rosbag play and record"),
]

# (symbol or library, kind of work); the first match wins.
KINDS = [
    (r"terrain_features::ops::pointwise", "backbone: pointwise convolutions (GEMM)"),
    (r"terrain_features::ops::depthwise", "backbone: depthwise convolutions"),
    (r"terrain_features::", "backbone: the rest"),
    (r"terrain_learn::superpixels|terrain_learn::frame::Segmented", "classifier: superpixels"),
    (r"terrain_learn::smooth", "classifier: smoothing"),
    (r"terrain_learn::", "classifier: head, labels, novelty"),
    (r"libopencv_calib3d", "stereo: OpenCV SGBM"),
    (r"terrain_geometry::stereo", "stereo: shrink, grey, cloud"),
    (r"terrain::hough|terrain::\(anonymous namespace\)::(refine|vote)", "ground: Hough"),
    (r"terrain_map::project|terrain_map::rolling_grid|PinholeCamera", "cost map: points and votes into the grid"),
    (r"terrain_map::planner", "planner: search"),
    (r"msg_convert|terrain_ros::", "message conversion"),
    (r"memmove|memcpy|memset", "copies and fills (memmove, memset)"),
    (r"kernel\.kallsyms", "kernel"),
]

LINE = re.compile(r"\s*(.+?)\s+(\d+)\s+([0-9a-f]+)\s+(.*)\((.*)\)\s*$")


def stage_of(comm, sym, dso):
    for pattern, stage in STAGES:
        if re.search(pattern, comm):
            if stage == "terrain_classifier" and comm.startswith("sub /stereo/lef"):
                if "opencv" in dso or "terrain_geometry::stereo" in sym:
                    return "terrain_stereo"
            return stage
    return "the rest (ROS master, kernel threads)"


def kind_of(comm, sym, dso):
    text = f"{sym} {dso}"
    for pattern, kind in KINDS:
        if re.search(pattern, text):
            return kind
    return f"the rest of {stage_of(comm, sym, dso)} (inlined closures, allocation)"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, required=True, help="how long perf recorded [s]")
    ap.add_argument("--rate-hz", type=float, required=True, help="the camera's rate during the replay [Hz]")
    ap.add_argument("--cores", type=int, required=True, help="cores perf sampled")
    args = ap.parse_args()
    stages, kinds, total = collections.Counter(), collections.Counter(), 0
    for line in sys.stdin:
        m = LINE.match(line.rstrip())
        if not m:
            continue
        comm, _tid, _ip, sym, dso = m.groups()
        total += 1
        stage = stage_of(comm, sym, dso)
        stages[stage] += 1
        if stage not in ("idle", "rosbag play and record", "the rest (ROS master, kernel threads)"):
            kinds[kind_of(comm, sym, dso)] += 1
    if total == 0:
        sys.exit("no samples read: pipe in `perf script -F comm,tid,ip,sym,dso`")
    # CPU a camera frame that one sample stands for [ms].
    ms_per_sample = args.cores * args.seconds * 1e3 / total / (args.seconds * args.rate_hz)
    print(f"{total} samples over {args.cores} cores, {args.seconds:g} s at {args.rate_hz:g} Hz")
    for title, counts in (("by stage (thread)", stages), ("by kind of work, in terrain_nav's stages", kinds)):
        print(f"\n{title}:\n| | share of the machine | CPU a frame |\n|---|---|---|")
        for name, n in counts.most_common():
            print(f"| {name} | {100 * n / total:.1f} % | {n * ms_per_sample:.1f} ms |")


if __name__ == "__main__":
    main()

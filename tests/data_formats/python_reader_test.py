#!/usr/bin/env python3
"""Runs the Python reader printed in lib/data_formats/EPISODE.md (numpy + PIL only, no dq code)
on episodes written by the C++ writer, and checks every value against expected.json.

Usage: python_reader_test.py EPISODE.md DATASET_DIR
"""
import json
import math
import re
import sys

import numpy as np

spec_path, data_dir = sys.argv[1], sys.argv[2]
spec = open(spec_path, encoding="utf-8").read()
blocks = re.findall(r"```python\n(.*?)```", spec, re.S)
reader = [b for b in blocks if "def read_episode" in b]
assert len(reader) == 1, "EPISODE.md must hold exactly one python block defining read_episode"
namespace = {}
exec(compile(reader[0], "EPISODE.md:reader", "exec"), namespace)
read_episode, load_color, load_depth = namespace["read_episode"], namespace["load_color"], namespace["load_depth"]

expected = json.load(open(f"{data_dir}/expected.json"))
failures = 0


def check(cond, what):
    global failures
    if not cond:
        failures += 1
        print("FAIL:", what)


for name, want in expected["episodes"].items():
    ep = read_episode(f"{data_dir}/{name}")
    fr = ep["frames"]
    check(len(fr) == len(want["seq"]), f"{name}: {len(fr)} frames, want {len(want['seq'])}")
    check(list(fr["seq"]) == want["seq"], f"{name}: seq {list(fr['seq'])}")
    check(np.array_equal(fr["t"], np.array(want["t"])), f"{name}: t")
    for key in ["tcp", "joints", "hand", "action_hand"]:
        check(np.array_equal(fr[key], np.array(want[key])), f"{name}: {key}")
    check(list(fr["clutch"]) == want["clutch"], f"{name}: clutch")
    check(list(fr["buttons"]) == want["buttons"], f"{name}: buttons")
    check(ep["meta"]["schema_version"] == 2, f"{name}: schema version")
    ages = fr["image_age_ms"]
    check(ages.shape == (len(fr), 2) and ages.dtype == np.float32, f"{name}: image_age_ms shape {ages.shape}")
    check(np.array_equal(ages[:, 0], np.array(want["image_age_ms_cam0"], dtype=np.float32)), f"{name}: image_age_ms")
    check(bool(np.all(np.isnan(ages[:, 1]))), f"{name}: an unmeasured age is NaN")

px = expected["pixel"]
ep = read_episode(f"{data_dir}/{px['episode']}")
cams = [c["name"] for c in ep["meta"]["cameras"]]
cam = cams.index(px["camera"])
color = load_color(ep, px["frame"], cam)
depth = load_depth(ep, px["frame"], cam)
check(color.shape == (px["height"], px["width"], 3) and color.dtype == np.uint8, f"color shape {color.shape}")
check(depth.shape == (px["height"], px["width"]) and depth.dtype == np.uint16, f"depth shape {depth.shape} {depth.dtype}")
check(list(color[px["y"], px["x"]]) == px["rgb"], f"rgb {list(color[px['y'], px['x']])} want {px['rgb']}")
check(int(depth[px["y"], px["x"]]) == px["depth"], f"depth {depth[px['y'], px['x']]} want {px['depth']}")
camera = ep["meta"]["cameras"][cam]
check(np.allclose(np.array(camera["K"]).reshape(3, 3).ravel(), expected["K"]), "K")
check(np.allclose(np.array(camera["base_T_cam"]).reshape(4, 4).ravel(), expected["base_T_cam"]), "base_T_cam")
check(math.isclose(camera["depth_scale"], 0.001), "depth scale")

bundle = np.load(f"{data_dir}/bundle.npz")
check(bundle["hand"].shape == (1, 6) and np.allclose(bundle["hand"][0], [0.5, 1.0, 1.5, 2.0, 2.5, 3.0]), "npz hand")
check(bundle["episode"].dtype == np.int32, "npz episode dtype")

print(f"python reader: {'OK' if failures == 0 else f'{failures} failures'}")
sys.exit(1 if failures else 0)

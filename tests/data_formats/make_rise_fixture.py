#!/usr/bin/env python3
"""Writes a small dataset in the public RISE real-world layout (as RISE's recorder leaves it)
plus expected.json with the values an importer must produce, and a malicious pickle.

The expected values are computed here independently of dq, by re-doing what RISE's training code
does (rise-policy/RISE dataset/realworld.py RealWorldDataset.__init__/__getitem__ indexing,
dataset/projector.py cam_to_base, load_point_cloud's depth scale): for each observation of the
reference camera, the chunk of the next NUM_ACTION TCP poses and gripper widths read from that
camera's own folder. Every camera folder holds *different* TCP and gripper streams, so reading
another camera's streams shows.

Usage: make_rise_fixture.py OUT_DIR PICKLE_PROTOCOL
"""
import io
import json
import os
import pickle
import sys

import numpy as np
from PIL import Image

out, proto = sys.argv[1], int(sys.argv[2])
calib_ts = "1700000000000"
# glob_b sorts before RISE's observation camera glob_a; glob_f has an 'f' (RISE: depth / 4000).
glob_a, glob_b, glob_f, inhand, uncal = "750612070851", "104122061850", "f0220485", "043322070878", "999999999999"
NUM_ACTION = 3


def save_pickled(path, obj):
    """np.save(path, obj, allow_pickle=True), but with the chosen pickle protocol (numpy
    always uses 3): the .npy header of an object array followed by the pickled array."""
    arr = np.array(obj, dtype=object)
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, np.lib.format.header_data_from_array_1_0(arr))
    with open(path, "wb") as f:
        f.write(buf.getvalue())
        pickle.dump(arr, f, protocol=proto)


def rot(axis, deg):
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    m = np.eye(4)
    i, j = [(1, 2), (0, 2), (0, 1)][axis]
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


def trans(x, y, z):
    m = np.eye(4)
    m[:3, 3] = [x, y, z]
    return m


cam_marker = {
    glob_a: (trans(0.1, -0.2, 0.9) @ rot(0, 160)).reshape(1, 4, 4),  # RISE stores (1, 4, 4)
    glob_b: trans(-0.3, 0.1, 1.1) @ rot(1, 25) @ rot(0, 150),
    glob_f: trans(0.2, 0.3, 0.8) @ rot(2, -30) @ rot(0, 140),
    inhand: trans(0.02, 0.01, 0.35) @ rot(2, 10),
}
os.makedirs(f"{out}/calib/{calib_ts}", exist_ok=True)
save_pickled(f"{out}/calib/{calib_ts}/extrinsics.npy", cam_marker)
calib_tcp = np.array([0.5, 0.0, 0.3, 0.0, 1.0, 0.0, 0.0])  # qw qx qy qz: 180 deg about x
np.save(f"{out}/calib/{calib_ts}/tcp.npy", calib_tcp)
save_pickled(f"{out}/calib/{calib_ts}/intrinsics.npy",
             {glob_a: np.array([[400.0, 0, 31.5, 0], [0, 401.0, 23.5, 0], [0, 0, 1, 0]]),
              glob_f: np.array([[380.0, 0, 32.5], [0, 381.0, 22.5], [0, 0, 1]])})

INHAND_CAM_TCP = np.array([[0, -1, 0, 0], [1, 0, 0, 0.077], [0, 0, 1, 0.2665], [0, 0, 0, 1]], dtype=float)


def xyzq_to_mat(p):
    w, x, y, z = p[3:7]
    m = np.eye(4)
    m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    m[:3, 3] = p[:3]
    return m


expected = {"cameras": {}, "demos": {}, "num_action": NUM_ACTION}
for serial in (glob_a, glob_b, glob_f):
    cam_to_base = (np.array(cam_marker[serial]).squeeze() @ np.linalg.inv(np.array(cam_marker[inhand]).squeeze())
                   @ INHAND_CAM_TCP @ np.linalg.inv(xyzq_to_mat(calib_tcp)))
    scale = 1000. if 'f' not in serial else 4000.  # realworld.py load_point_cloud
    expected["cameras"][serial] = {"base_T_cam": np.linalg.inv(cam_to_base).ravel().tolist(),
                                   "depth_scale": 1.0 / scale}
    # The marker in the base frame through this camera: base_T_cam @ cam_T_marker (RISE's E[c]).
    expected.setdefault("marker_in_base", {})[serial] = (
        np.linalg.inv(cam_to_base) @ np.array(cam_marker[serial]).squeeze()).ravel().tolist()

rng = np.random.default_rng(0)
# (part, name, frames, frames kept by finish_time, timestamp.txt contents)
demos = [("train", "scene_0000", 5, 4, calib_ts + "\n"),
         ("train", "scene_0001", 4, 10, calib_ts + "  \t\n"),   # trailing blanks: RISE rstrip()s
         ("val", "scene_0002", 6, 6, calib_ts)]
for d, (part, name, n, finish_after, ts_text) in enumerate(demos):
    demo = f"{out}/{part}/{name}"
    os.makedirs(demo, exist_ok=True)
    stamps = [1700000100000 + 100 * i + 1000 * d for i in range(n)]
    finish = stamps[min(finish_after, n) - 1]
    json.dump({"finish_time": finish, "operator": "alice"}, open(f"{demo}/metadata.json", "w"))
    open(f"{demo}/timestamp.txt", "w").write(ts_text)
    for cam_i, serial in enumerate((glob_a, glob_b, glob_f, inhand, uncal)):
        for sub in ("color", "depth", "tcp", "gripper_command"):
            os.makedirs(f"{demo}/cam_{serial}/{sub}", exist_ok=True)
        for i, t in enumerate(stamps):
            ts = t - (3 if cam_i == 1 else 0)  # second camera 3 ms earlier
            color = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
            Image.fromarray(color).save(f"{demo}/cam_{serial}/color/{ts}.png")
            depth = (600 + np.arange(48 * 64).reshape(48, 64) % 400 + i + 7 * cam_i).astype(np.uint16)
            Image.fromarray(depth).save(f"{demo}/cam_{serial}/depth/{ts}.png")
            # Each camera's folder has its own TCP and gripper streams.
            q = np.array([np.cos(0.1 * i + 0.05 * cam_i), np.sin(0.1 * i + 0.05 * cam_i), 0, 0])
            q = q / np.linalg.norm(q)
            tcp = np.concatenate([[0.4 + 0.01 * i + 0.1 * cam_i, -0.1 - 0.02 * cam_i, 0.2 + d * 0.01 + 0.003 * i * i],
                                  q, [0.0] * 6])
            np.save(f"{demo}/cam_{serial}/tcp/{ts}.npy", tcp)
            np.save(f"{demo}/cam_{serial}/gripper_command/{ts}.npy", np.array([100.0 * i + 37 * i * i + 11 * cam_i, 0, 0]))
            if cam_i == 0 and i == 2 and d == 0:
                expected["pixel"] = {"demo": name, "frame": 2, "serial": serial,
                                     "rgb_at_5_3": color[3, 5].tolist(), "depth_at_5_3": int(depth[3, 5])}

    # RealWorldDataset, reference camera glob_a, num_obs = 1, num_action = NUM_ACTION.
    cam_path = f"{demo}/cam_{glob_a}"
    frame_ids = [int(os.path.splitext(x)[0]) for x in sorted(os.listdir(f"{cam_path}/color"))
                 if int(os.path.splitext(x)[0]) <= finish]
    with open(f"{demo}/timestamp.txt") as f:
        assert f.readline().rstrip() == calib_ts
    obs = []
    for cur_idx in range(len(frame_ids) - 1):
        action_pad_after = max(0, NUM_ACTION - (len(frame_ids) - 1 - cur_idx))
        frame_end = min(len(frame_ids), cur_idx + NUM_ACTION + 1)
        action_frame_ids = frame_ids[cur_idx + 1: frame_end] + frame_ids[-1:] * action_pad_after
        tcps = [np.load(f"{cam_path}/tcp/{fid}.npy")[:7].tolist() for fid in action_frame_ids]
        grips = [float(np.load(f"{cam_path}/gripper_command/{fid}.npy")[0] / 1000. * 0.095) for fid in action_frame_ids]
        obs.append({"frame_id": frame_ids[cur_idx], "action_tcp": tcps, "action_gripper": grips,
                    "tcp": np.load(f"{cam_path}/tcp/{frame_ids[cur_idx]}.npy")[:7].tolist()})
    expected["demos"][name] = {"part": part, "frames": len(frame_ids), "observations": obs}

# RISE's all/ holds every demo again (here as copies): an importer must not take them twice.
os.makedirs(f"{out}/all", exist_ok=True)
for part, name, *_ in demos:
    os.symlink(os.path.abspath(f"{out}/{part}/{name}"), f"{out}/all/{name}")

json.dump(expected, open(f"{out}/expected.json", "w"))

# A pickle that would run a shell command if loaded with pickle.load: must be refused.
evil = f"{out}_evil"
os.makedirs(f"{evil}/calib/{calib_ts}", exist_ok=True)


class Evil:
    def __reduce__(self):
        return (os.system, ("echo pwned > /tmp/dq-evil-pickle-ran",))


with open(f"{evil}/calib/{calib_ts}/extrinsics.npy", "wb") as f:
    np.lib.format.write_array(f, np.array({glob_a: Evil()}, dtype=object), allow_pickle=True)
np.save(f"{evil}/calib/{calib_ts}/tcp.npy", calib_tcp)
os.makedirs(f"{evil}/scene_0000/cam_{glob_a}/color", exist_ok=True)
json.dump({"finish_time": 1}, open(f"{evil}/scene_0000/metadata.json", "w"))
open(f"{evil}/scene_0000/timestamp.txt", "w").write(calib_ts + "\n")

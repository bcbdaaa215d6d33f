#!/usr/bin/env python3
"""Writes the seed corpora of the fuzz harnesses: tests/fuzz/corpus/<name>/seed_*.

A few valid inputs and a few near-valid ones per harness, each a few KB at most. Inputs of
fixed findings are committed beside them as crash_* (never written by this script).
Re-run after changing a format:  python3 tests/fuzz/make_corpus.py
"""
import json
import os
import pickle
import struct
import sys
import zlib

ROOT = os.path.dirname(os.path.abspath(__file__))
CORPUS = os.path.join(ROOT, "corpus")
REPO = os.path.dirname(os.path.dirname(ROOT))


def put(name, seed, data):
    d = os.path.join(CORPUS, name)
    os.makedirs(d, exist_ok=True)
    if isinstance(data, str):
        data = data.encode()
    with open(os.path.join(d, "seed_" + seed), "wb") as f:
        f.write(data)


# ---- npy ---------------------------------------------------------------------------------
def npy(descr, shape, data, major=1, fortran=False, pad=True):
    shp = "(" + ", ".join(str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
    h = "{'descr': '%s', 'fortran_order': %s, 'shape': %s, }" % (descr, "True" if fortran else "False", shp)
    lenfmt = "<H" if major == 1 else "<I"
    pre = 10 if major == 1 else 12
    if pad:
        h += " " * ((64 - (pre + len(h) + 1) % 64) % 64)
    h += "\n"
    return b"\x93NUMPY" + bytes([major, 0]) + struct.pack(lenfmt, len(h)) + h.encode() + data


def seeds_npy():
    put("npy", "f8_2x3", npy("<f8", [2, 3], struct.pack("<6d", 0, 1, 2, 3.5, -4, 1e300)))
    put("npy", "f4_vec", npy("<f4", [4], struct.pack("<4f", 1, 2, 3, 4)))
    put("npy", "i4_v2", npy("<i4", [3], struct.pack("<3i", -1, 0, 7), major=2))
    put("npy", "u1_scalar", npy("|u1", [], b"\x05"))
    put("npy", "b1_empty", npy("|b1", [0, 5], b""))
    put("npy", "i8_fortran", npy("<i8", [2, 2], struct.pack("<4q", 1, 2, 3, 4), fortran=True))
    put("npy", "u2_u4", npy("<u2", [2], struct.pack("<2H", 1, 65535)))
    put("npy", "truncated", npy("<f8", [10], struct.pack("<2d", 1, 2)))
    put("npy", "huge_shape", npy("<f8", [4611686018427387904, 4], b""))
    put("npy", "neg_shape", npy("<f4", [-1], b""))
    put("npy", "big_endian", npy(">f8", [1], struct.pack(">d", 1)))
    put("npy", "object", npy("|O", [1], b""))


# ---- safetensors -------------------------------------------------------------------------
def st(header, data=b"", pad=True):
    h = json.dumps(header, separators=(",", ":"))
    if pad:
        h += " " * ((8 - len(h) % 8) % 8)
    return struct.pack("<Q", len(h)) + h.encode() + data


def seeds_safetensors():
    w = struct.pack("<6f", *range(6))
    put("safetensors", "f32", st({"w": {"dtype": "F32", "shape": [2, 3], "data_offsets": [0, 24]}}, w))
    put("safetensors", "meta_two", st({"__metadata__": {"format": "pt"},
                                       "a": {"dtype": "F16", "shape": [2], "data_offsets": [0, 4]},
                                       "b": {"dtype": "I64", "shape": [], "data_offsets": [4, 12]}},
                                      b"\x00\x3c\x00\xc0" + struct.pack("<q", 7)))
    put("safetensors", "bf16_f64", st({"x": {"dtype": "BF16", "shape": [1], "data_offsets": [0, 2]},
                                       "y": {"dtype": "F64", "shape": [1], "data_offsets": [2, 10]}},
                                      b"\x80\x3f" + struct.pack("<d", 2.5)))
    put("safetensors", "u8_bool_i8", st({"u": {"dtype": "U8", "shape": [2], "data_offsets": [0, 2]},
                                         "v": {"dtype": "BOOL", "shape": [1], "data_offsets": [2, 3]},
                                         "z": {"dtype": "I8", "shape": [0], "data_offsets": [3, 3]}}, b"\x01\x02\x01"))
    put("safetensors", "overlap", st({"a": {"dtype": "F32", "shape": [2], "data_offsets": [0, 8]},
                                      "b": {"dtype": "F32", "shape": [2], "data_offsets": [4, 12]}}, bytes(12)))
    put("safetensors", "huge_shape", st({"a": {"dtype": "F32", "shape": [4611686018427387904, 4], "data_offsets": [0, 0]}}))
    put("safetensors", "past_end", st({"a": {"dtype": "F32", "shape": [2], "data_offsets": [0, 8]}}, bytes(4)))
    put("safetensors", "bad_len", struct.pack("<Q", 1 << 62) + b"{}")
    put("safetensors", "unknown_dtype", st({"a": {"dtype": "F8", "shape": [1], "data_offsets": [0, 1]}}, b"\x00"))


# ---- pickle ------------------------------------------------------------------------------
def seeds_pickle():
    plain = {"extrinsics": [[1.0, 0.0, 0.0, 0.5], [0.0, 1.0, 0.0, 0.0]], "name": "cam", "ids": (1, 2, 3),
             "raw": b"\x00\x01", "flag": True, "none": None, "big": 1 << 70, "neg": -5}
    for proto in (0, 2, 4, 5):
        put("pickle", "plain_p%d" % proto, pickle.dumps(plain, protocol=proto))
    put("pickle", "nested_list", pickle.dumps([[[[1, 2], [3]]]], protocol=2))
    put("pickle", "memo_shared", pickle.dumps([[1.5]] * 3, protocol=4))
    put("pickle", "global_os", b"cos\nsystem\n(S'true'\ntR.")
    # BINBYTES8 claiming 2^64 - 1 bytes (the length overflow of issue 29).
    put("pickle", "len8_overflow", b"\x80\x04\x8e" + b"\xff" * 8 + b"abc.")
    # A list that appends itself through the memo: [l] with l in l.
    put("pickle", "self_ref", b"\x80\x02]q\x00h\x00a.")
    put("pickle", "deep", b"\x80\x02" + b"]" * 200 + b"." )
    put("pickle", "truncated", pickle.dumps(plain, protocol=4)[:40])
    # An object .npy whose payload is a pickle (what np.save(allow_pickle=True) writes): the
    # numpy reconstruct call is what the unpickler reads; this one holds a plain dict instead.
    hdr = npy("|O", [], b"")
    put("pickle", "npy_object_dict", hdr + pickle.dumps({"a": [1.0, 2.0]}, protocol=2))
    put("pickle", "npy_numeric", npy("<f8", [2], struct.pack("<2d", 1, 2)))


# ---- YAML: config, rig, protocol, task ---------------------------------------------------
def read(rel):
    with open(os.path.join(REPO, rel), "rb") as f:
        return f.read()


def seeds_yaml():
    put("yaml", "small_config", read("trainers/configs/small.yaml"))
    put("yaml", "anchors", "base: &b {lr: 0.001, betas: [0.9, 0.999]}\nrun:\n  <<: *b\n  lr: 0.01\nlist: [*b, *b]\n"
                           "opt.lr=0.5\nrun.betas=[1, 2]\n")
    # Aliases of aliases: 3^8 values (within the bounds), and nesting past the 128-level bound. (A
    # seed at the 500,000-value bound takes 2.7 s to refuse in a release build, over 10 s under
    # ASan: a libFuzzer timeout, so none is in the corpus; tests/core/config_test.cc has one.)
    laughs = "a0: &a0 [x, x, x]\n" + "".join("a%d: &a%d [*a%d, *a%d, *a%d]\n" % (i, i, i - 1, i - 1, i - 1) for i in range(1, 8))
    put("yaml", "laughs", laughs)
    put("yaml", "deep", "x: " + "[" * 130 + "]" * 130 + "\n")
    put("yaml", "scalars", "i: 12\nf: -1.5e300\nh: 0x1F\no: 0o17\ninf: .inf\nnan: .nan\nb: yes\nn: ~\n"
                           "s: 'quoted'\nd: \"esc\\u00e9\\t\"\nbig: 123456789012345678901234567890\n"
                           "multi: |\n  line\n  two\ntags: !!str 5\nset: !!set {a, b}\n")
    put("yaml", "docs", "---\na: 1\n...\n---\nb: 2\n")
    put("yaml", "bad_indent", "a:\n  b: 1\n c: 2\n")


RIG = """backend: real
calibration: calib/20261217T000000Z
control_hz: 15
arm: {driver: flexiv, serial: Rizon4-062077}
hand: {driver: rohand, port: /dev/ttyUSB0, node: 3}
glove: {driver: gforce, port: /dev/ttyACM0}
vr: {driver: webxr, port: 8443, base_R: [0, -1, 0, 0, 0, 1, -1, 0, 0], scale: 0.5}
safety: {box_min: [0.2, -0.4, 0.0], box_max: [0.8, 0.4, 0.4], max_speed: 0.25, max_angular_speed: 1.8}
cameras:
  - {name: global_left, driver: realsense, serial: "750612070851", max_image_age: 0.2}
  - {name: global_right, driver: playback, source: data/ep_000003, loop: true}
"""


def seeds_rig():
    put("rig", "real", RIG)
    put("rig", "sim", "backend: sim\nsim: {width: 640, height: 480, wrist: true}\ncontrol_hz: 10\n")
    put("rig", "spacemouse", "backend: sim\nspacemouse: {driver: spnav, base_R: [1, 0, 0, 0, 0, 1, 0, 1, 0]}\n")
    put("rig", "bad_box", "backend: sim\nsafety: {box_min: [0.3, 0.2, 0.05], box_max: [0.7, 0.2, 0.5]}\n")
    put("rig", "bad_key", "backend: real\narm: {driver: emulated, bogus: 1}\n")
    put("rig", "alias", "backend: sim\ncameras: &c [{name: a, driver: playback, source: x}]\nsafety: *c\n")


def seeds_protocol():
    put("protocol", "shipped", read("docs/results/shipped-policy/protocol.yaml"))
    put("protocol", "full", "task: pick_place\ntrials: 3\nseeds: [1, 2, 3]\nphases: [grasp, place]\nmax_steps: 300\n"
                            "backend: sim\npolicies:\n  - {name: A, ckpt: runs/a, ensemble: avg, replan_every: 4}\n"
                            "  - {name: B, ckpt: runs/b, inference: async, realtime: false, inference_steps: 4}\n")
    put("protocol", "bad_type", "task: pick_place\ntrials: many\nphases: grasp\npolicies: {name: A}\n")
    put("protocol", "huge", "task: t\ntrials: 99999999999\nseed_start: -1\nmax_steps: 1e400\npolicies: [{}]\n")


def seeds_task():
    put("task", "pick_place", read("lib/sim/assets/pick_place.yaml"))
    put("task", "toast_bread", read("lib/sim/assets/toast_bread.yaml"))
    put("task", "mesh", "name: mesh_task\ndescription: a mesh\ntime_limit: 10\nobjects:\n"
                        "  - name: cube\n    mesh: {file: cube.obj, scale: 1.5}\n    xy: [[0.4, 0.5], [-0.1, 0.1]]\n"
                        "    yaw: [-10, 10]\n    mass: 0.05\nphases:\n  - name: lift\n    all:\n"
                        "      - lifted: {object: cube, height: 0.05}\n")
    put("task", "missing_mesh", "name: m\ntime_limit: 5\nobjects:\n  - name: x\n    mesh: {file: none.obj}\n"
                                "    xy: [0.5, 0]\nphases: [{name: p, all: [{lifted: {object: x, height: 0.1}}]}]\n")
    put("task", "injected_name", "name: inj\ntime_limit: 5\nobjects:\n"
                                 "  - name: 'x\"/><include file=\"/etc/passwd\"/><body name=\"y'\n"
                                 "    shape: box\n    size: [0.02, 0.02, 0.02]\n    xy: [0.5, 0]\n"
                                 "phases: [{name: p, all: [{lifted: {object: x, height: 0.1}}]}]\n")


# ---- XR messages, glove frames, Modbus-RTU frames ----------------------------------------
def xr_msg(p=(0.1, 1.2, -0.3), q=(0, 0, 0, 1), trigger=True, squeeze=False, hand=None, t=1.5):
    m = {"v": 1, "t": t, "pose": list(p) + list(q),
         "buttons": [{"pressed": trigger, "value": 1.0 if trigger else 0.0}, {"pressed": squeeze, "value": 0.0}],
         "axes": [0.0, 0.0, 0.1, -0.2]}
    if hand is not None:
        m["hand"] = hand
    return json.dumps(m, separators=(",", ":"))


def xr_hand():
    # 25 XRHand joints of a roughly open right hand, metres: wrist, then 4 per thumb, 5 per finger.
    joints = [[0.0, 1.0, -0.3]]
    for d, n in enumerate((4, 5, 5, 5, 5)):
        x = -0.03 + 0.015 * d
        for k in range(n):
            joints.append([round(x, 4), round(1.0 + 0.02 * (k + 1), 4), round(-0.3 - 0.005 * k, 4)])
    return {"handedness": "right", "joints": joints}


def seeds_xr():
    lines = [xr_msg(t=1.0 + 0.02 * i, p=(0.1 + 0.01 * i, 1.2, -0.3)) for i in range(5)]
    put("xr", "follow", "\n".join(lines) + "\n")
    put("xr", "pause", "\n".join([xr_msg(), xr_msg(squeeze=True), xr_msg(p=(0.5, 1.0, 0.0))]) + "\n")
    put("xr", "hand", xr_msg(hand=xr_hand()) + "\n")
    put("xr", "far_rotated", xr_msg(p=(99.0, -99.0, 99.0), q=(0.7071, 0, 0.7071, 0)) + "\n" + xr_msg(p=(-99, 99, -99)) + "\n")
    put("xr", "bad", '{"v":2,"pose":[0,0,0,0,0,0,1]}\n{"v":1,"pose":[1e308,0,0,0,0,0,1]}\nnot json\n'
                     '{"v":1,"pose":[0,0,0,0,0,0,1],"buttons":[{"pressed":1}]}\n')


def glove_frame(raw, side=None):
    data = (bytes([side]) if side is not None else b"") + struct.pack("<6H", *raw)
    lrc = len(data)
    for b in data:
        lrc ^= b
    return b"\x55\xaa" + bytes([len(data)]) + data + bytes([lrc])


def seeds_glove():
    put("glove", "frames", glove_frame([1000, 2000, 3000, 4000, 5000, 6000], side=1) +
        glove_frame([60000, 200, 60000, 200, 60000, 200]) + glove_frame([0] * 6, side=0))
    put("glove", "noise_between", b"\x00\x55\x55\xaa" + glove_frame([1, 2, 3, 4, 5, 6]) + b"\xaa\x55" +
        glove_frame([7] * 6, side=1))
    bad = bytearray(glove_frame([1, 2, 3, 4, 5, 6]))
    bad[-1] ^= 1
    put("glove", "bad_lrc", bytes(bad) + glove_frame([9] * 6))
    put("glove", "oversized", b"\x55\xaa\xff" + bytes(70) + glove_frame([3] * 6))
    put("glove", "four_channels", b"\x55\xaa\x08" + bytes(8) + b"\x08" + glove_frame([4] * 6))


def crc16(b):
    c = 0xFFFF
    for x in b:
        c ^= x
        for _ in range(8):
            c = (c >> 1) ^ 0xA001 if c & 1 else c >> 1
    return c


def rtu(b):
    c = crc16(b)
    return bytes(b) + bytes([c & 0xFF, c >> 8])


def seeds_modbus():
    read_req = rtu([2, 0x03, 0x03, 0xE8, 0x00, 0x06])
    write_single = rtu([2, 0x06, 0x04, 0x4C, 0x12, 0x34])
    vals = [1000, 2000, 3000, 4000, 5000, 6000]
    write_multi = rtu([2, 0x10, 0x04, 0x4C, 0x00, 0x06, 12] + [x for v in vals for x in (v >> 8, v & 0xFF)])
    put("modbus", "requests", read_req + write_single + write_multi)
    put("modbus", "unknown_function", rtu([2, 0x2B]) + read_req)
    bad = bytearray(write_multi)
    bad[-1] ^= 0xFF
    put("modbus", "bad_crc", bytes(bad) + read_req)
    put("modbus", "short_count", rtu([2, 0x10, 0x04, 0x4C, 0x00, 0x7F, 0x00]))
    put("modbus", "partial", read_req[:5])


# ---- episodes ----------------------------------------------------------------------------
def png(width, height, depth16=False):
    rows = b""
    for y in range(height):
        if depth16:
            rows += b"\x00" + b"".join(struct.pack(">H", 500 + 10 * x + y) for x in range(width))
        else:
            rows += b"\x00" + bytes((x * 30 + y * 7 + c * 50) & 0xFF for x in range(width) for c in range(3))

    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", width, height, 16 if depth16 else 8, 0 if depth16 else 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b"")


def layout(arm_dof, cameras, schema):
    fields, off = [], 0

    def add(name, dtype, count, scalar, elem):
        nonlocal off
        fields.append([name, dtype, [] if scalar else [count], off])
        off += elem * count

    add("magic", "<u4", 1, True, 4)
    add("seq", "<u4", 1, True, 4)
    add("t", "<f8", 1, True, 8)
    add("tcp", "<f8", 7, False, 8)
    add("joints", "<f8", arm_dof, False, 8)
    add("hand", "<f8", 6, False, 8)
    add("action_tcp", "<f8", 7, False, 8)
    add("action_hand", "<f8", 6, False, 8)
    add("clutch", "|u1", 1, True, 1)
    add("pad", "|u1", 3, False, 1)
    add("buttons", "<u4", 1, True, 4)
    add("cam_mask", "<u4", 1, True, 4)
    if schema >= 2 and cameras > 0:
        add("image_age_ms", "<f4", cameras, False, 4)
    add("crc32", "<u4", 1, True, 4)
    return {"record_size": off, "byte_order": "little", "fields": fields,
            "crc32": "zlib CRC-32 of bytes [0, record_size - 4)"}


def record(seq, t, arm_dof, cameras, schema, cam_mask):
    b = struct.pack("<IId", 0x31525144, seq, t)
    b += struct.pack("<7d", 0.5, 0.0, 0.3, 0, 0, 0, 1)
    b += struct.pack("<%dd" % arm_dof, *[0.1 * i for i in range(arm_dof)])
    b += struct.pack("<6d", *[0.2] * 6)
    b += struct.pack("<7d", 0.5, 0.01, 0.3, 0, 0, 0, 1)
    b += struct.pack("<6d", *[0.3] * 6)
    b += struct.pack("<B3xII", seq % 2, 1, cam_mask)
    if schema >= 2 and cameras > 0:
        b += struct.pack("<%df" % cameras, *[33.0] * cameras)
    return b + struct.pack("<I", zlib.crc32(b) & 0xFFFFFFFF)


def meta(arm_dof, cams, schema, w, h):
    cameras = [{"name": n, "width": w, "height": h, "K": [10.0, 0, w / 2, 0, 10.0, h / 2, 0, 0, 1],
                "base_T_cam": [1.0, 0, 0, 0.5, 0, 1, 0, 0, 0, 0, 1, 0.6, 0, 0, 0, 1], "depth_scale": 0.001,
                "distortion": [], "has_color": True, "has_depth": True, "serial": "sim-0", "model": "fuzz"}
               for n in cams]
    return json.dumps({"schema": "dq.episode", "schema_version": schema, "task": "pick_place", "arm_dof": arm_dof,
                       "control_rate_hz": 10.0, "start_time_unix": 1797060537.0, "source": "sim", "operator": "scripted",
                       "robot": "flexiv_rizon4", "hand": "rohand", "cameras": cameras,
                       "lowdim": layout(arm_dof, len(cams), schema), "extra": {"seed": 1}}, separators=(",", ":"))


ANN = json.dumps({"schema": "dq.annotations", "outcome": "success", "notes": "",
                  "phases": [{"name": "grasp", "success": True, "frame": 1}], "extra": {}}, separators=(",", ":"))


def pack(files):
    out = b""
    for name, body in files:
        out += b"@@dq:" + name.encode() + b"\n" + (body.encode() if isinstance(body, str) else body) + b"\n"
    return out


def seeds_episode():
    w, h = 8, 6
    # Schema 2, one camera, two frames with images.
    recs = record(0, 0.0, 7, 1, 2, 1) + record(1, 0.1, 7, 1, 2, 1)
    imgs = []
    for s in range(2):
        imgs += [("cameras/cam0/color/%06d.png" % s, png(w, h)), ("cameras/cam0/depth/%06d.png" % s, png(w, h, True))]
    put("episode", "v2_images", pack([("meta.json", meta(7, ["cam0"], 2, w, h)), ("lowdim.bin", recs),
                                      ("annotations.json", ANN)] + imgs))
    # Schema 1, two cameras, three frames, no images (cam_mask 0).
    recs1 = b"".join(record(s, 0.1 * s, 7, 2, 1, 0) for s in range(3))
    put("episode", "v1_noimages", pack([("meta.json", meta(7, ["left", "right"], 1, w, h)), ("lowdim.bin", recs1),
                                        ("annotations.json", ANN)]))
    # An open episode (no annotations) with a torn last record: recoverable.
    put("episode", "torn_open", pack([("meta.json", meta(6, [], 2, w, h)),
                                      ("lowdim.bin", b"".join(record(s, 0.1 * s, 6, 0, 2, 0) for s in range(2)) +
                                       record(2, 0.2, 6, 0, 2, 0)[:50])]))
    # A bad CRC, a repeated timestamp, a recovery.json excluding a frame.
    bad = bytearray(record(1, 0.1, 7, 0, 2, 0))
    bad[20] ^= 1
    put("episode", "bad_records", pack([("meta.json", meta(7, [], 2, w, h)),
                                        ("lowdim.bin", record(0, 0.0, 7, 0, 2, 0) + bytes(bad) +
                                         record(2, 0.0, 7, 0, 2, 0) + record(3, 0.3, 7, 0, 2, 0)),
                                        ("recovery.json", '{"excluded_seqs":[3]}'), ("annotations.json", ANN)]))
    # A frame whose images are missing / of the wrong size, and an orphan image.
    put("episode", "bad_images", pack([("meta.json", meta(7, ["cam0"], 2, w, h)),
                                       ("lowdim.bin", record(0, 0.0, 7, 1, 2, 1) + record(1, 0.1, 7, 1, 2, 1)),
                                       ("cameras/cam0/color/000000.png", png(w + 1, h)),
                                       ("cameras/cam0/depth/000000.png", png(w, h, True)[:40]),
                                       ("cameras/cam0/color/000007.png", png(w, h)),
                                       ("annotations.json", ANN)]))
    put("episode", "newer_schema", pack([("meta.json", meta(7, [], 3, w, h)), ("lowdim.bin", b"")]))


def main():
    for f in (seeds_npy, seeds_safetensors, seeds_pickle, seeds_yaml, seeds_rig, seeds_protocol, seeds_task,
              seeds_xr, seeds_glove, seeds_modbus, seeds_episode):
        f()
    total = 0
    for d, _, files in os.walk(CORPUS):
        for n in files:
            total += os.path.getsize(os.path.join(d, n))
    print("corpus: %d bytes" % total, file=sys.stderr)


if __name__ == "__main__":
    main()

#!/usr/bin/python3
"""Reads a tether-dataset HDF5 with h5py (an independent reader: Debian's python3-h5py) and checks
robomimic's schema and the values. Exit 0 when everything holds; otherwise one line per problem.
Usage: check_robomimic_hdf5.py DATASET_DIR
"""
import json
import sys

import h5py
import numpy as np

folder = sys.argv[1]
problems = []


def need(cond, what):
    if not cond:
        problems.append(what)


with open(folder + "/split.json") as f:
    split = json.load(f)
with open(folder + "/normalization.json") as f:
    norm = json.load(f)
with open(folder + "/dataset.json") as f:
    manifest = json.load(f)
episode_of = {e["id"]: e for e in manifest["episodes"]}

with h5py.File(folder + "/dataset.hdf5", "r") as f:
    data = f["data"]
    env_args = json.loads(data.attrs["env_args"])  # robomimic: json.loads(f["data"].attrs["env_args"])
    need("env_name" in env_args and "env_kwargs" in env_args and "type" in env_args, "env_args lacks env_name/type/env_kwargs")
    masks = {k: [e.decode("utf-8") for e in np.array(f["mask/" + k][:])] for k in ("train", "valid")}
    demos = sorted(data.keys(), key=lambda d: int(d[5:]))
    need(sorted(masks["train"] + masks["valid"]) == sorted(demos), "mask/train + mask/valid != data/ demos")
    need(not set(masks["train"]) & set(masks["valid"]), "a demo in both masks")
    total = 0
    eval_ids = set(split.get("eval", []))
    for d in demos:
        g = data[d]
        n = int(g.attrs["num_samples"])
        total += n
        ep = g.attrs["episode_id"]
        need(ep not in eval_ids, f"{d}: eval episode {ep} is in the training file")
        want = "train" if d in masks["train"] else "valid"
        need(ep in split.get(want, []), f"{d}: episode {ep} is in mask/{want} but not in split {want}")
        need(episode_of[ep]["outcome"] == "success", f"{d}: a failed episode is a demonstration")
        a = g["actions"][:]
        need(a.shape == (n, 7), f"{d}: actions shape {a.shape}")
        need(np.all(a >= -1) and np.all(a <= 1), f"{d}: actions outside [-1, 1]")
        raw = g["actions_raw"][:]
        h = norm["hdf5_actions"]
        rebuilt = np.clip((raw - np.array(h["action_offset"])) / np.array(h["action_scale"]), -1, 1)
        need(np.allclose(rebuilt, a, atol=1e-9), f"{d}: actions are not actions_raw normalized with normalization.json")
        st = norm["step_actions"]
        steps = np.clip((g["actions_target_step_raw"][:] - np.array(st["action_offset"])) / np.array(st["action_scale"]), -1, 1)
        need(np.allclose(steps, g["actions_target_step"][:], atol=1e-9), f"{d}: actions_target_step not normalized as saved")
        need(g["step_valid"][-1] == 0, f"{d}: the last frame has a next step")
        for k in ("rewards", "dones", "engaged", "timestamps", "step_valid"):
            need(g[k].shape == (n,), f"{d}: {k} shape {g[k].shape}")
        need(g["dones"][-1] == 1 and g["dones"][:-1].sum() == 0, f"{d}: dones is not 1 only at the end")
        need(g["rewards"][-1] == 1, f"{d}: a successful demo ends without reward")
        for k, w in (("tcp_pos", 3), ("tcp_quat", 4), ("tcp_rot6d", 6), ("gripper_opening", 1), ("gripper_closed", 1), ("cube_pos_rel", 3),
                     ("cube_quat_rel", 4), ("cube_yaw_rel", 1), ("goal_pos_rel", 3), ("joint_pos", 7)):
            shape = g["obs/" + k].shape
            need(shape == (n, w), f"{d}: obs/{k} shape {shape}")
        q = g["obs/tcp_quat"][:]
        need(np.allclose(np.linalg.norm(q, axis=1), 1, atol=1e-6), f"{d}: tcp_quat not unit")
        t = g["timestamps"][:]
        need(np.all(np.diff(t) > 0), f"{d}: timestamps not increasing")
        rate = env_args["env_kwargs"]["control_rate_hz"]
        need(abs(np.median(np.diff(t)) - 1.0 / rate) < 1e-6, f"{d}: frame period is not 1/{rate} s")
        need(g["engaged"][:].sum() > 0.5 * n, f"{d}: fewer than half the frames engaged")
    need(int(data.attrs["total"]) == total, f"data.attrs['total'] {data.attrs['total']} != {total}")

for p in problems:
    print("robomimic schema:", p)
print(f"checked {len(demos)} demos, {total} frames: {'OK' if not problems else str(len(problems)) + ' problems'}")
sys.exit(1 if problems else 0)

#!/usr/bin/env python3
"""Merges tools/bench/seal-compare's JSON files into bench-seal.json and writes its table into
docs/performance.md between the seal-compare markers through tools/bench/tables.py (generated, never typed).

Which figures carry the targets, and why: the live 1 kHz end-to-end p99 moves by more than 5 %
between rounds of the *same* build (each round starts five processes whose timer phases land
anew), so the rounds beside the commit before sealing are shown, not judged. What sealing adds
to that p99 is measured inside each run instead: the bench sends a bare and a sealed LCM hop
alternately every period, and the end-to-end path has three sealed hops. CPU likewise: the live
stack's CPU swings by tens of points with the host's load, so sealing's cost is the lockstep
loop's process CPU time, sealed against unsealed on the same seeds (tether-bench-seal-loop)."""
import json
import os
import statistics
import sys
import time

tmp, rounds, out, version, base = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4], sys.argv[5]
E2E_SEALED_HOPS = 3  # device sample -> mapper, target -> servo, command -> follower


def load(name):
    with open(os.path.join(tmp, name + ".json")) as f:
        return json.load(f)


runs = {w: {"p50_ms": [], "p99_ms": [], "cpu_percent": [], "bare_hop_p50_ms": [], "bare_hop_p99_ms": [],
            "sealed_hop_p50_ms": [], "sealed_hop_p99_ms": []} for w in ("unsealed", "sealed")}
for r in range(1, rounds + 1):
    for w in ("unsealed", "sealed"):
        stages = load(f"pipeline-{w}-{r}")["runs"][0]["stages"]
        runs[w]["p50_ms"].append(stages["acquire_state"]["p50_ms"])
        runs[w]["p99_ms"].append(stages["acquire_state"]["p99_ms"])
        for hop in ("bare_hop", "sealed_hop"):
            runs[w][f"{hop}_p50_ms"].append(stages[hop]["p50_ms"])
            runs[w][f"{hop}_p99_ms"].append(stages[hop]["p99_ms"])
        runs[w]["cpu_percent"].append(load(f"cpu-{w}-{r}")["stack_cpu_percent"])
loop = load("seal-loop")
seal = {}
for b in load("seal")["benchmarks"]:
    if b.get("aggregate_name") == "median":
        seal[b["run_name"]] = b["cpu_time"] / 1000.0 if b.get("time_unit") == "ns" else b["cpu_time"]

rows = []
for r in range(rounds):
    u, s = runs["unsealed"], runs["sealed"]
    rows.append((f"round {r + 1}: 1 kHz e2e p50 / p99, before sealing vs sealed",
                 f'{u["p50_ms"][r]:.3f} / {u["p99_ms"][r]:.3f} ms vs {s["p50_ms"][r]:.3f} / {s["p99_ms"][r]:.3f} ms', "-", None))
all99 = runs["unsealed"]["p99_ms"] + runs["sealed"]["p99_ms"]
m_before, m_sealed = statistics.median(runs["unsealed"]["p99_ms"]), statistics.median(runs["sealed"]["p99_ms"])
rows.append((f"1 kHz e2e p99, median of {rounds} rounds: before sealing vs sealed (the rounds span "
             f"{min(all99):.2f}-{max(all99):.2f} ms)", f"{m_before:.3f} vs {m_sealed:.3f} ms", "within 5 %",
             m_sealed <= 1.05 * m_before))
# Inside each run: what sealing adds per hop, times the sealed hops of the end-to-end path.
shares = []
for w in ("unsealed", "sealed"):
    for r in range(rounds):
        d = runs[w]["sealed_hop_p99_ms"][r] - runs[w]["bare_hop_p99_ms"][r]
        shares.append((d, E2E_SEALED_HOPS * max(d, 0.0) / runs["sealed"]["p99_ms"][r]))
d50 = [runs[w]["sealed_hop_p50_ms"][r] - runs[w]["bare_hop_p50_ms"][r] for w in runs for r in range(rounds)]
rows.append((f"sealed hop minus bare hop, same run, {2 * rounds} runs: p50 / p99 (median)",
             f"{1e3 * statistics.median(d50):+.1f} / {1e3 * statistics.median([d for d, _ in shares]):+.1f} us", "-", None))
share_list = sorted(share for _, share in shares)
median_share, worst = statistics.median(share_list), share_list[-1]
rows.append((f"what sealing adds to the 1 kHz e2e p99: {E2E_SEALED_HOPS} sealed hops x (sealed - bare hop p99) / e2e p99, "
             f"median of {2 * rounds} runs (worst)", f"{100 * median_share:.2f} % ({100 * worst:.2f} %)", "within 5 %",
             median_share <= 0.05))
pts = loop["sealing_points"]
rows.append((f"sealing's CPU on the loop (tether-bench-seal-loop, {loop['pairs']} sealed/unsealed pairs, "
             f"{loop['simulated_s_per_run']:.1f} s simulated each): median (range)",
             f"{loop['sealing_points_median']:+.2f} points of one core ({min(pts):+.2f} .. {max(pts):+.2f})", "within +3 points",
             max(pts) <= 3.0))
for r in range(rounds):
    uc, sc = runs["unsealed"]["cpu_percent"][r], runs["sealed"]["cpu_percent"][r]
    rows.append((f"round {r + 1}: live whole-stack CPU, before sealing vs this build", f"{uc:.1f} % vs {sc:.1f} %", "-", None))
cmd = seal.get("sealed/command", 0) - seal.get("plain/command", 0)
rows.append(("seal + open one command (sealed minus plain encode/decode, median)", f"{cmd:.2f} us", "<= 2 us", cmd <= 2.0))
for kind in ("state", "heartbeat"):
    rows.append((f"seal + open one {kind}", f'{seal.get(f"sealed/{kind}", 0) - seal.get(f"plain/{kind}", 0):.2f} us', "-", None))
rows.append(("refuse a forgery (bad MAC) / a plain message",
             f'{seal.get("refuse_bad_mac", 0):.2f} / {seal.get("refuse_unsealed", 0):.3f} us', "-", None))
rows.append(("MAC alone over a command: HMAC-SHA-256 by OpenSSL (what seals) / by libsodium / "
             "libsodium HMAC-SHA-512-256 / keyed BLAKE2b-256",
             " / ".join(f'{seal.get(k, 0):.2f}' for k in ("mac_hmac_sha256_openssl", "mac_hmac_sha256_sodium",
                                                          "mac_hmac_sha512_256", "mac_blake2b_256")) + " us", "-", None))
rows.append(("an Ed25519 signature check over a command (per-sender identity, not used)",
             f'{seal.get("verify_ed25519", 0):.1f} us', "-", None))


def met(v):
    return "-" if v is None else ("met" if v else "**not met**")


table = ["| figure | value | target | |", "|---|---|---|---|"] + [f"| {a} | {b} | {c} | {met(d)} |" for a, b, c, d in rows]
result = {"date": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()), "software": version, "base": base, "rounds": rounds,
          "pipeline_and_cpu": runs, "seal_loop": loop, "seal_us": seal,
          "rows": [{"figure": a, "value": b, "target": c, "met": d} for a, b, c, d in rows]}
with open(out, "w") as f:
    json.dump(result, f, indent=2)
print("\n".join(table))

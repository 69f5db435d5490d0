#!/usr/bin/env python3
"""Merges tools/bench/seal-compare's JSON files into bench-seal.json and writes its table into
README.md between the seal-compare markers (the table is generated, never typed)."""
import json
import os
import sys
import time

tmp, rounds, out, readme, version, base = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4], sys.argv[5], sys.argv[6]


def load(name):
    with open(os.path.join(tmp, name + ".json")) as f:
        return json.load(f)


runs = {w: {"p50_ms": [], "p99_ms": [], "cpu_percent": []} for w in ("unsealed", "sealed")}
for r in range(1, rounds + 1):
    for w in ("unsealed", "sealed"):
        e2e = load(f"pipeline-{w}-{r}")["runs"][0]["stages"]["acquire_state"]
        runs[w]["p50_ms"].append(e2e["p50_ms"])
        runs[w]["p99_ms"].append(e2e["p99_ms"])
        runs[w]["cpu_percent"].append(load(f"cpu-{w}-{r}")["stack_cpu_percent"])
seal = {}
for b in load("seal")["benchmarks"]:
    if b.get("aggregate_name") == "median":
        seal[b["run_name"]] = b["cpu_time"] / 1000.0 if b.get("time_unit") == "ns" else b["cpu_time"]
rows, targets = [], {}
for r in range(rounds):
    u99, s99 = runs["unsealed"]["p99_ms"][r], runs["sealed"]["p99_ms"][r]
    uc, sc = runs["unsealed"]["cpu_percent"][r], runs["sealed"]["cpu_percent"][r]
    rows.append((f"round {r + 1}: 1 kHz e2e p50 / p99, unsealed vs sealed",
                 f'{runs["unsealed"]["p50_ms"][r]:.3f} / {u99:.3f} ms vs {runs["sealed"]["p50_ms"][r]:.3f} / {s99:.3f} ms',
                 "p99 within 5 %", s99 <= 1.05 * u99))
    rows.append((f"round {r + 1}: whole-stack CPU, unsealed vs sealed", f"{uc:.1f} % vs {sc:.1f} % ({sc - uc:+.1f} points)",
                 "within +3 points", sc - uc <= 3.0))
cmd = seal.get("sealed/command", 0) - seal.get("plain/command", 0)
rows.append(("seal + open one command (sealed minus plain encode/decode, median)", f"{cmd:.2f} us", "<= 2 us", cmd <= 2.0))
for kind in ("state", "heartbeat"):
    rows.append((f"seal + open one {kind}", f'{seal.get(f"sealed/{kind}", 0) - seal.get(f"plain/{kind}", 0):.2f} us', "-", None))
rows.append(("refuse a forgery (bad MAC) / a plain message", f'{seal.get("refuse_bad_mac", 0):.2f} / {seal.get("refuse_unsealed", 0):.3f} us', "-", None))
rows.append(("MAC alone over a command: HMAC-SHA-256 by OpenSSL (what seals) / by libsodium / "
             "libsodium HMAC-SHA-512-256 / keyed BLAKE2b-256",
             " / ".join(f'{seal.get(k, 0):.2f}' for k in ("mac_hmac_sha256_openssl", "mac_hmac_sha256_sodium",
                                                          "mac_hmac_sha512_256", "mac_blake2b_256")) + " us", "-", None))


def met(v):
    return "-" if v is None else ("met" if v else "**not met**")


table = ["| figure | value | target | |", "|---|---|---|---|"] + [f"| {a} | {b} | {c} | {met(d)} |" for a, b, c, d in rows]
result = {"date": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()), "software": version, "base": base, "rounds": rounds,
          "pipeline_and_cpu": runs, "seal_us": seal, "rows": [{"figure": a, "value": b, "target": c, "met": d} for a, b, c, d in rows]}
with open(out, "w") as f:
    json.dump(result, f, indent=2)
text = open(readme).read()
begin, end = "<!-- seal-compare:begin -->", "<!-- seal-compare:end -->"
if begin in text and end in text:
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    intro = (f"\n`tools/bench/seal-compare`, {result['date']}, {rounds} alternating rounds, sealed ({version}) beside "
             f"the loop before sealing ({base}); JSON: `{os.path.basename(out)}`.\n\n")
    text = head + begin + intro + "\n".join(table) + "\n" + end + tail
    open(readme, "w").write(text)
print("\n".join(table))

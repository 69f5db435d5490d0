#!/usr/bin/python3
"""The spread of a learned-policy recipe over independent collections (deploy/policy-cycle --runs R).

Usage: tools/eval/spread.py OUT
Reads OUT/run-*/eval/report.json (the validation-selected checkpoint: replay and closed loop) and
OUT/run-*/eval-last/epoch-*/report.json (the last epochs the card keeps, closed loop), and writes
OUT/spread.json and OUT/spread.md: every run with its Wilson interval, the mean and the min-max
over runs, for the validation-selected checkpoint and for the mean of the kept last epochs.
"""
import glob
import json
import math
import os
import sys


def wilson(k, n, z=1.96):
    if n == 0:
        return (0.0, 0.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def closed_loop(report):
    b = report["baselines"]["closed_loop"]
    return b["successes"], b["attempts"], b.get("motion_commands_while_revoked", 0)


def run_summary(run_dir):
    with open(os.path.join(run_dir, "eval", "report.json")) as f:
        r = json.load(f)
    k, n, revoked = closed_loop(r)
    s = {"run": os.path.basename(run_dir), "closed_loop": {"successes": k, "attempts": n, "rate": k / n if n else 0,
                                                          "wilson95": wilson(k, n)},
         "motion_commands_while_revoked": revoked, "failure_categories": r["baselines"]["closed_loop"]["failure_categories"]}
    rp = r["baselines"].get("replay")
    if rp:
        s["replay"] = {"recorded_successes": rp.get("recorded_successes", 0),
                       "reproduced": rp.get("recorded_successes_reproduced", 0),
                       "outcomes_reproduced": rp.get("outcomes_reproduced", 0), "attempts": rp["attempts"]}
    last = []
    for p in sorted(glob.glob(os.path.join(run_dir, "eval-last", "epoch-*", "report.json"))):
        with open(p) as f:
            lk, ln, lrev = closed_loop(json.load(f))
        last.append({"epoch": int(os.path.basename(os.path.dirname(p))[6:]), "successes": lk, "attempts": ln,
                     "rate": lk / ln if ln else 0})
        s["motion_commands_while_revoked"] += lrev
    s["last_epochs"] = last
    s["last_epochs_mean_rate"] = sum(x["rate"] for x in last) / len(last) if last else None
    try:
        with open(os.path.join(run_dir, "cycle.json")) as f:
            s["cycle"] = json.load(f)
    except FileNotFoundError:
        pass
    try:
        with open(os.path.join(run_dir, "checkpoint", "checkpoint.json")) as f:
            ck = json.load(f)
        s["best_epoch"] = ck.get("best_epoch", ck.get("extra", {}).get("best_epoch"))
    except (FileNotFoundError, json.JSONDecodeError):
        pass
    return s


def pct(x):
    return "%.0f%%" % (100 * x)


def markdown(summary):
    """The spread table and its summary lines (also rendered into docs/guides/policy.md by tools/bench/tables.py)."""
    runs = summary["runs"]
    last = [r["last_epochs_mean_rate"] for r in runs if r["last_epochs_mean_rate"] is not None]
    md = ["Spread over %d independent collections (`tools/eval/spread.py`, from `run-*/eval/report.json` and `run-*/eval-last/*/report.json`)." % len(runs), "",
          "| run | seeds | closed loop, validation-selected checkpoint | last epochs (closed loop each) | their mean | replay of recorded successes | total time |",
          "|---|---|---|---|---|---|---|"]
    for r in runs:
        c = r["closed_loop"]
        lo, hi = c["wilson95"]
        cyc = r.get("cycle", {})
        seeds = "%d–%d" % (cyc["first_seed"], cyc["first_seed"] + cyc["episodes"] - 1) if cyc else "?"
        last_cells = ", ".join("ep %d: %d/%d" % (x["epoch"], x["successes"], x["attempts"]) for x in r["last_epochs"]) or "–"
        mean_last = pct(r["last_epochs_mean_rate"]) if r["last_epochs_mean_rate"] is not None else "–"
        rp = r.get("replay")
        rp_cell = "%d/%d" % (rp["reproduced"], rp["recorded_successes"]) if rp else "–"
        t = "%d min" % round(cyc.get("total_s", 0) / 60) if cyc else "?"
        md.append("| %s | %s | %d/%d = %s (95%% CI %s–%s) | %s | %s | %s | %s |" % (
            r["run"], seeds, c["successes"], c["attempts"], pct(c["rate"]), pct(lo), pct(hi), last_cells, mean_last, rp_cell, t))
    md += ["", "Closed loop, validation-selected: mean **%s**, min–max %s–%s." % (
        pct(summary["closed_loop_mean"]), pct(summary["closed_loop_min"]), pct(summary["closed_loop_max"]))]
    if last:
        md.append("Closed loop, mean of the kept last epochs: mean **%s**, min–max %s–%s." % (
            pct(summary["last_epochs_mean"]), pct(summary["last_epochs_min"]), pct(summary["last_epochs_max"])))
    md.append("Motion commands while REVOKED, over every attempt: %d." % summary["motion_commands_while_revoked"])
    return md


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    out = sys.argv[1]
    runs = [run_summary(d) for d in sorted(glob.glob(os.path.join(out, "run-*"))) if os.path.isdir(d)]
    if not runs:
        sys.exit("spread.py: no %s/run-*/eval/report.json" % out)
    rates = [r["closed_loop"]["rate"] for r in runs]
    last = [r["last_epochs_mean_rate"] for r in runs if r["last_epochs_mean_rate"] is not None]
    summary = {"runs": runs,
               "closed_loop_mean": sum(rates) / len(rates), "closed_loop_min": min(rates), "closed_loop_max": max(rates),
               "last_epochs_mean": sum(last) / len(last) if last else None,
               "last_epochs_min": min(last) if last else None, "last_epochs_max": max(last) if last else None,
               "motion_commands_while_revoked": sum(r["motion_commands_while_revoked"] for r in runs)}
    with open(os.path.join(out, "spread.json"), "w") as f:
        json.dump(summary, f, indent=2)
    md = markdown(summary)
    with open(os.path.join(out, "spread.md"), "w") as f:
        f.write("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Merges the benchmark JSON files of tools/bench/run-all into bench-results.json, with the
machine they ran on and each target checked (issue 8's, tightened by issue 22); prints the summary
table (Markdown). The pipeline ran --pipeline-runs times in a row (pipeline-1.json ...): a
latency target counts as met only when it holds in every run."""
import json
import os
import platform
import sys
import time

tmp, out, elapsed, version = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]


def load(name):
    with open(os.path.join(tmp, name + ".json")) as f:
        return json.load(f)


def cpu_model():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


results = {name: load(name) for name in ("servo", "logger", "lockstep", "cpu", "calibrate", "retarget", "step")}
pipeline_runs = []
for i in range(1, 10):
    if os.path.exists(os.path.join(tmp, f"pipeline-{i}.json")):
        pipeline_runs.append(load(f"pipeline-{i}"))
results["pipeline"] = pipeline_runs[0]
results["pipeline_repeats"] = pipeline_runs
mem_gib = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
machine = {"cpu": cpu_model(), "cores": os.cpu_count(), "memory_gib": round(mem_gib, 1), "kernel": platform.release(),
           "date": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()), "software": version, "elapsed_s": elapsed}

rows = []  # (figure, value, target, met)
n_runs = len(pipeline_runs)
for k, first in enumerate(results["pipeline"]["runs"]):
    rate = int(first["rate_hz"])
    runs = [r["runs"][k] for r in pipeline_runs]
    e2e = [r["stages"]["acquire_state"] for r in runs]
    ratios = [r["ratio_e2e_p50_to_3_hops"] for r in runs]
    rows.append((f"pipeline {rate} Hz, {n_runs} runs: end-to-end p50 / p99 / max",
                 "; ".join(f'{e["p50_ms"]:.3f} / {e["p99_ms"]:.3f} / {e["max_ms"]:.3f}' for e in e2e) + " ms",
                 "p99 <= 1 ms in every run" if rate == 1000 else "-",
                 all(e["p99_ms"] <= 1.0 for e in e2e) if rate == 1000 else None))
    if all("acquire_first_state" in r["stages"] for r in runs):
        fe = [r["stages"]["acquire_first_state"] for r in runs]
        rows.append((f"pipeline {rate} Hz, {n_runs} runs: end-to-end of each sample once (its first state) p50 / p99",
                     "; ".join(f'{e["p50_ms"]:.3f} / {e["p99_ms"]:.3f}' for e in fe) + " ms",
                     "p99 <= 1 ms in every run" if rate == 1000 else "-",
                     all(e["p99_ms"] <= 1.0 for e in fe) if rate == 1000 else None))
    st = first["stages"]
    rows.append((f"pipeline {rate} Hz: stages p50 (acquire->mapped, mapped->command, command->state), first run",
                 f'{st["acquire_mapped"]["p50_ms"]:.3f}, {st["mapped_command"]["p50_ms"]:.3f}, {st["command_state"]["p50_ms"]:.3f} ms', "-", None))
    if all("lcm_hop" in r["stages"] for r in runs):
        # Since the direct transport (common/transport/udpm_bus.hpp) the bare hop is Tether's own;
        # the comparator, a raw LCM hop (lcm::LCM at both ends), is measured beside it.
        rows.append((f"pipeline {rate} Hz: raw LCM hop (lcm::LCM both ends) p50 / p99", "; ".join(f'{r["stages"]["lcm_hop"]["p50_ms"]:.3f} / {r["stages"]["lcm_hop"]["p99_ms"]:.3f}' for r in runs) + " ms", "-", None))
        lcm_ratios = [r["stages"]["acquire_state"]["p50_ms"] / (3 * r["stages"]["lcm_hop"]["p50_ms"]) for r in runs]
        rows.append((f"pipeline {rate} Hz: e2e p50 / (3 x raw LCM hop p50), each run", ", ".join(f"{x:.2f}" for x in lcm_ratios), "<= 1.5 in every run",
                     all(x <= 1.5 for x in lcm_ratios)))
        rows.append((f"pipeline {rate} Hz: bare hop on the services' transport (direct udpm) p50 / p99", "; ".join(f'{r["stages"]["bare_hop"]["p50_ms"]:.3f} / {r["stages"]["bare_hop"]["p99_ms"]:.3f}' for r in runs) + " ms", "-", None))
        rows.append((f"pipeline {rate} Hz: e2e p50 / (3 x bare hop p50 on the same transport), each run (stricter)", ", ".join(f"{x:.2f}" for x in ratios), "-", None))
    else:
        rows.append((f"pipeline {rate} Hz: bare LCM hop p50 / p99", "; ".join(f'{r["stages"]["bare_hop"]["p50_ms"]:.3f} / {r["stages"]["bare_hop"]["p99_ms"]:.3f}' for r in runs) + " ms", "-", None))
        rows.append((f"pipeline {rate} Hz: e2e p50 / (3 x bare hop p50), each run", ", ".join(f"{x:.2f}" for x in ratios), "<= 1.5 in every run",
                     all(x <= 1.5 for x in ratios)))
servo = {}
for b in results["servo"]["benchmarks"]:
    if b.get("aggregate_name") == "median":
        servo[b["run_name"]] = b["real_time"]
for arm in ("arm7", "arm6"):
    c, n, k = servo.get(f"servo_cycle/{arm}/collision"), servo.get(f"servo_cycle/{arm}/no_collision"), servo.get(f"kdl_wdls_solve/{arm}")
    if c is not None:
        rows.append((f"servo cycle {arm}, collision on (median)", f"{c:.1f} us", "<= 30 us", c <= 30))
        rows.append((f"servo cycle {arm}, no collision / bare KDL wdls solve", f"{n:.1f} / {k:.1f} us", "-", None))
lg = results["logger"]["zero_loss_max_rate_hz"]


def clean_up_to(key):
    """The highest rate such that every trial up to it lost nothing (one lossy trial ends it)."""
    best = 0
    for t in sorted(results["logger"]["trials"], key=lambda t: t["aggregate_rate_hz"]):
        if t[key]["lost"] != 0:
            break
        best = t["aggregate_rate_hz"]
    return best


strict = {k: clean_up_to(k) for k in ("tether_logger", "lcm_logger")}
losses = "; ".join(f'{t["aggregate_rate_hz"]:.0f}/s: {t["tether_logger"]["lost"]} vs {t["lcm_logger"]["lost"]}' for t in results["logger"]["trials"])
rows.append(("logger: highest zero-loss trial, tether-logger / lcm-logger", f'{lg["tether_logger"]:.0f} / {lg["lcm_logger"]:.0f} msg/s', "-", None))
rows.append(("logger: zero loss at every rate up to, tether-logger / lcm-logger", f'{strict["tether_logger"]:.0f} / {strict["lcm_logger"]:.0f} msg/s',
             ">= 20000 and >= lcm-logger", strict["tether_logger"] >= 20000 and strict["tether_logger"] >= strict["lcm_logger"]))
rows.append(("logger: messages lost per trial, tether-logger vs lcm-logger", losses, "-", None))
ls = results["lockstep"]
off, on, bare = (ls[k]["real_time_factor"] for k in ("cameras_off", "cameras_on", "bare_mj_step"))
rows.append(("lockstep real-time factor, cameras off / on / bare mj_step", f"{off:.1f} / {on:.1f} / {bare:.0f} x", ">= 20x cameras off", off >= 20))
if "bare_mj_step_same_episodes" in ls:
    same = ls["bare_mj_step_same_episodes"]
    ok = same["identical_to_loop"]
    rows.append(("lockstep cameras off / bare mj_step of the same episodes (their recorded controls replayed), same run",
                 f'{off / same["real_time_factor"]:.2f} (bare {same["real_time_factor"]:.0f} x; replay {"identical to" if ok else "DIVERGED from"} the loop)',
                 ">= 0.5", ok and off / same["real_time_factor"] >= 0.5))
    rows.append(("lockstep cameras off / bare mj_step of the scene at rest, same run", f"{off / bare:.2f}", "-", None))
    rows.append(("lockstep cameras off: mj_step inside the loop, share of its wall time",
                 f'{ls["cameras_off"]["mj_step_in_loop_s"] / ls["cameras_off"]["wall_s"] * 100:.0f} % '
                 f'({ls["cameras_off"]["mj_step_in_loop_s"] / same["wall_s"]:.2f}x the bare replay of the same steps)', "-", None))
else:
    rows.append(("lockstep cameras off / bare mj_step of the same scene, same run", f"{off / bare:.2f}", ">= 0.5", off / bare >= 0.5))
rows.append(("lockstep cameras on", f"{on:.1f} x real time", ">= 8x", on >= 8))
if "cameras_off_memq" in ls:
    rows.append(("lockstep cameras off on LCM's memq:// bus (TETHER_LOCKSTEP_BUS=memq), same run", f'{ls["cameras_off_memq"]["real_time_factor"]:.1f} x', "-", None))
cpu = results["cpu"]
per = ", ".join(f'{k} {v["cpu_percent_mean"]:.1f}' for k, v in sorted(cpu["services"].items()))
rows.append(("CPU whole stack, cameras off (% of one core)", f'{cpu["stack_cpu_percent"]:.1f} %', "<= 35 %", cpu["stack_cpu_percent"] <= 35))
rows.append(("CPU per service (%)", per, "-", None))
if "lcm_reference" in cpu:
    ref = cpu["lcm_reference"]
    rows.append(("CPU whole stack, the same session on LCM's receive thread (TETHER_TRANSPORT=lcm), same run", f'{ref["stack_cpu_percent"]:.1f} %', "-", None))
# The same supervised session's recorded episodes (default rates: 90 Hz device, 500 Hz servo floor).
lat = cpu.get("latency", {}).get("stages", {})


def stage(name, q):
    return lat[name]["all"][q] / 1e3 if name in lat else float("nan")


if "acquire->first command" in lat:
    rows.append(("process session, default rates: acquire -> first command carrying the sample, p50 / p99",
                 f'{stage("acquire->first command", "median_us"):.3f} / {stage("acquire->first command", "p99_us"):.3f} ms', "p50 <= 0.5 ms",
                 stage("acquire->first command", "median_us") <= 0.5))
    rows.append(("process session, default rates: acquire -> first state carrying the sample, p50 / p99",
                 f'{stage("acquire->first state", "median_us"):.3f} / {stage("acquire->first state", "p99_us"):.3f} ms', "p99 <= 3 ms",
                 stage("acquire->first state", "p99_us") <= 3.0))
    rows.append(("process session, default rates: age of every command / state (sample-and-hold of the 90 Hz device), p50 / p99",
                 f'{stage("mapped->command", "median_us"):.2f} / {stage("mapped->command", "p99_us"):.2f}; '
                 f'{stage("acquire->state", "median_us"):.2f} / {stage("acquire->state", "p99_us"):.2f} ms', "-", None))

step = {r["variant"]: r for r in results["step"]["runs"]}
rows.append((f'step response ({results["step"]["step_m"] * 1e3:.0f} mm, {results["step"]["robot"]}): follower 90 % shipped / all limits relaxed; servo command 90 %',
             f'{step["shipped"]["state_t90_ms"]:.0f} / {step["all_relaxed"]["state_t90_ms"]:.0f} ms; {step["shipped"]["command_t90_ms"]:.0f} ms',
             "-", None))
cal = results["calibrate"]
shipped = next(a for a in cal["accuracy"] if a["noise_mm"] == 0.3 and a["capture_window_s"] == 0.5)
rows.append(("calibration at 0.3 mm tracker noise: translation / rotation error, max over stances",
             f'{shipped["translation_max_mm"]:.2f} mm / {shipped["rotation_max_deg"]:.3f} deg', "<= 1 mm / 0.1 deg",
             shipped["translation_max_mm"] <= 1.0 and shipped["rotation_max_deg"] <= 0.1))
named = all(cal["mistakes"][c].get(c if c != "correct" else "accepted", 0) == sum(cal["mistakes"][c].values()) for c in cal["mistakes"])
rows.append(("calibration: every synthetic convention mistake named as itself (and the correct device accepted)",
             "yes" if named else "no", "all", named))
rows.append(("calibration: fit of a two-run rehearsal (median) / capture core per sample",
             f'{cal["cost"]["fit_two_runs_median_us"]:.1f} us / {cal["cost"]["capture_core_ns_per_sample"]:.0f} ns', "-", None))

rt = results["retarget"]
rows.append((f'hand retargeting ({rt["hand"]}, {rt["variables"]} variables): solve time per frame p50 / p99',
             f'{rt["solve_time"]["p50_us"]:.0f} / {rt["solve_time"]["p99_us"]:.0f} us', "p50 <= 1 ms", rt["solve_time"]["p50_us"] <= 1000))
rows.append(("hand retargeting: optimizer joint-limit violations / self-collisions (pose suite x 3 sizes + transitions)",
             f'{rt["optimizer_limit_violations"]} / {rt["optimizer_self_collisions"]}', "0 / 0",
             rt["optimizer_limit_violations"] == 0 and rt["optimizer_self_collisions"] == 0))
pinch = [p for p in rt["poses"] if p["pinch_pose"]]
rows.append(("hand retargeting: pinch error on the pinch poses, optimizer / joint copy (mean)",
             f'{sum(p["optimizer"]["pinch_mm"] for p in pinch) / len(pinch):.1f} / {sum(p["joint_copy"]["pinch_mm"] for p in pinch) / len(pinch):.1f} mm',
             "lower on every pinch pose", rt["pinch_better_on_every_pinch_pose"]))

results["machine"] = machine
results["summary"] = [{"figure": r[0], "value": r[1], "target": r[2], "met": r[3]} for r in rows]
with open(out, "w") as f:
    json.dump(results, f, indent=2)
print(f"Machine: {machine['cpu']}, {machine['cores']} cores, {machine['memory_gib']} GiB, Linux {machine['kernel']}; "
      f"{machine['date']}; {version}; run-all took {elapsed} s\n")
print("| figure | value | target | met |\n|---|---|---|---|")
for fig, val, tgt, met in rows:
    print(f"| {fig} | {val} | {tgt} | {'-' if met is None else ('yes' if met else '**no**')} |")
print(f"\nwrote {out}")

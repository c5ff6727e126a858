#!/usr/bin/env python3
"""The equal-budget table (issue 47) from the runs' own reports, as Markdown.

    python3 experiments/equal-budget/table.py [RUNS_DIR]

Per arm that has a test report (`runs/<arm>/eval.json`): its parameters (from the run's log,
`runs/log-<arm>.txt`), best validation and its step (`train.jsonl`), the test means (mean
distance, EMD, velocity JSD, max-density error) and the stress suite's verdict with the failing
cases (`stress.json`; "—" while it has not run). Arms still training are listed with their
last logged step.
"""
import json
import pathlib
import re
import sys

runs = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else pathlib.Path(__file__).parent / "runs")
rows, training = [], []
for arm in sorted(p for p in runs.iterdir() if p.is_dir() and (p / "train.jsonl").exists()):
    log = [json.loads(l) for l in (arm / "train.jsonl").read_text().splitlines() if l.strip()]
    vals = [(r["valid_mean_distance"], r["step"]) for r in log if r.get("valid_mean_distance") is not None]
    best = min(vals) if vals else None
    text = (runs / f"log-{arm.name}.txt").read_text() if (runs / f"log-{arm.name}.txt").exists() else ""
    params = re.search(r"training \w+ \((\d+) parameters\)", text)
    params = f"{int(params.group(1)):,}" if params else "?"
    if not (arm / "eval.json").exists():
        training.append(f"{arm.name} (step {log[-1]['step'] if log else 0})")
        continue
    m = json.loads((arm / "eval.json").read_text())["mean"]
    verdict = "—"
    if (arm / "stress.json").exists():
        cases = json.loads((arm / "stress.json").read_text())["cases"]
        failed = [c["case"] for c in cases if c["failures"]]
        verdict = f"{len(failed)} of {len(cases)} fail" + (f" ({', '.join(failed)})" if failed else "")
    rows.append(
        f"| `{arm.name}` | {params} | {best[0]:.4f} m ({best[1]}) | {m['mean_distance']:.3f} m | {m['emd']:.3g} m² "
        f"| {m['velocity_jsd']:.3f} | {m['max_density_deviation']:.3f} | {verdict} |"
    )
print("| arm | parameters | best validation (step) | test mean distance | EMD | velocity JSD | max-density error | stress suite |")
print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | --- |")
print("\n".join(rows))
if training:
    print(f"\nStill training: {', '.join(training)}.")

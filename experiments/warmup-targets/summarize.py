"""The A/B table of experiments/warmup-targets (results.md): per run, the test metrics of its
best checkpoint (`dmcf train`'s evaluation, eval.json), its last validation, and the stress
suite's failures on the 5- and 40-particle test columns (stress.sh).
    python3 experiments/warmup-targets/summarize.py
"""
import json
import pathlib

here = pathlib.Path(__file__).parent
print("| rule | seed | best step | test mean dist (m) | EMD (m²) | vel JSD | max-ρ dev | one-step dist (m) | last valid (m) | stress fails, 5 / 40 particles |")
print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
for run in sorted((here / "runs").glob("*-seed*")):
    ev = json.loads((run / "eval.json").read_text())
    m = ev["mean"]
    log = [json.loads(l) for l in (run / "train.jsonl").read_text().splitlines()]
    valid = [r for r in log if "valid_mean_distance" in r]
    best = min(valid, key=lambda r: r["valid_mean_distance"])
    fails = []
    for scene in ["sim_0000_00", "sim_0002_00"]:
        f = run / f"stress-{scene}.json"
        if f.exists():
            cases = json.loads(f.read_text())["cases"]
            failed = [c["case"] for c in cases if c["failures"]]
            fails.append(f"{len(failed)} ({', '.join(failed)})" if failed else "0")
        else:
            fails.append("–")
    rule, seed = run.name.rsplit("-seed", 1)
    print(
        f"| {rule} | {seed} | {best['step']} | {m['mean_distance']:.4e} | {m['emd']:.3e} | {m['velocity_jsd']:.4f} | "
        f"{m['max_density_deviation']:.4f} | {ev['one_step']['mean_distance']:.3e} | {valid[-1]['valid_mean_distance']:.4f} | "
        f"{' / '.join(fails)} |"
    )

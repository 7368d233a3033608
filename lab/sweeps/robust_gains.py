"""The sweep that chose the robust law's default gains (issue 17, item 8).

Runs the robustness benchmark (scenarios/robustness.toml) once per candidate of
`[controller.adaptation.robust] gamma_scale` and `sigma_scale`, through the `experiment` binary,
and prints, per candidate, the robust law's last-window error on every robot, its worst ratio to
the paper's law on the robots where eq. (1) holds, and its worst error where it does not; and
the author's eight (scenarios/author-eight.toml) under the robust law over 170-200 s, clean and
with the author's noise on seeds 1-3. The candidate chosen is, among those within the acceptance
bounds (worst ratio at most 1.1; the eight at most 0.005 m clean and 0.010 m noisy), the one with
the smallest worst error where eq. (1) does not hold: robustness first, once accuracy is won.

usage: python3 lab/sweeps/robust_gains.py [--experiment target/release/experiment]
"""

import argparse
import json
import pathlib
import subprocess
import sys
import tempfile

# rows where eq. (1) describes the robot (the rest: delays, servo, noise)
EQ1 = ["model", "load", "line", "circle", "preset", "estimate-3x"]
GAMMA = [1.0, 2.0, 3.0, 4.0, 5.0]
SIGMA = [1.0, 3.0]


def run(exe: str, scenario: str, gamma: float, sigma: float, out: pathlib.Path) -> dict:
    text = pathlib.Path(scenario).read_text()
    text += f"\n[controller.adaptation.robust]\ngamma_scale = {gamma}\nsigma_scale = {sigma}\n"
    f = out / f"g{gamma}-s{sigma}.toml"
    f.write_text(text)
    subprocess.run([exe, str(f), "--no-plots", "--out", str(out / f.stem)], check=True, capture_output=True)
    summary = json.loads((out / f.stem / "summary.json").read_text())
    last = {}
    for r in summary["runs"]:
        if "/" not in r["name"]:
            continue
        robot, law = r["name"].split("/")
        last.setdefault(robot, {})[law] = r["windows"][-1]["mean_dist_error_m"]
    return last


EIGHT_RUNS = """
[[runs]]
name = "clean/robust"
controller = { adaptation = { law = "robust" } }
""" + "".join(
    f"""
[[runs]]
name = "noise-{seed}/robust"
plant = {{ noise = {{ seed = {seed}, pos_std_m = 0.01, u_std = 0.014, w_std = 0.014 }} }}
controller = {{ adaptation = {{ law = "robust" }} }}
"""
    for seed in (1, 2, 3)
)


def eight(exe: str, gamma: float, sigma: float, out: pathlib.Path) -> dict:
    """The author's eight's last window (170-200 s) per run: clean, noise-1..3."""
    f = out / "eight.toml"
    f.write_text(pathlib.Path("scenarios/author-eight.toml").read_text() + EIGHT_RUNS)
    return {k: v["robust"] for k, v in run(exe, str(f), gamma, sigma, out).items() if "robust" in v}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--experiment", default="target/release/experiment")
    ap.add_argument("--scenario", default="scenarios/robustness.toml")
    a = ap.parse_args()
    best = None
    with tempfile.TemporaryDirectory() as d:
        for g in GAMMA:
            for s in SIGMA:
                last = run(a.experiment, a.scenario, g, s, pathlib.Path(d))
                ratio = max(last[k]["robust"] / last[k]["paper"] for k in EQ1)
                other = max(v["robust"] for k, v in last.items() if k not in EQ1)
                e = eight(a.experiment, g, s, pathlib.Path(d))
                noisy = max(v for k, v in e.items() if k.startswith("noise"))
                cells = " ".join(f"{k}={v['robust']:.4f}" for k, v in last.items())
                print(
                    f"gamma x{g:<4} sigma x{s:<4} worst ratio {ratio:.2f}  worst elsewhere {other:.4f} m  "
                    f"eight {e['clean']:.4f} m clean, {noisy:.4f} m noisy  {cells}"
                )
                ok = ratio <= 1.1 and e["clean"] <= 0.005 and noisy <= 0.010
                if ok and (best is None or (other, ratio) < best[0]):
                    best = ((other, ratio), g, s)
    if best is None:
        print("no candidate within 1.1x of the paper's law on every eq. (1) row")
        return 1
    print(f"chosen: gamma_scale = {best[1]}, sigma_scale = {best[2]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

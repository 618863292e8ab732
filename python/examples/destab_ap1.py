"""Fig. destab_ap1 of the paper from Python: the dq currents and PCC voltages
of the Table I converter with the conventional virtual admittance, f_ff
stepped from 50 Hz to 1500 Hz at t = 4 s on the SCR-18 grid whose C_g gives
a 160 Hz anti-resonance (110 Hz and 210 Hz in the dq frame).

    python examples/destab_ap1.py [--out DIR] [--show]

(a) the whole run, (b) zoomed on the growing oscillation. The title of (b)
gives the oscillation the run summary found after the step (frequency and
growth rate, estimated from the signal) and the eigenvalue verdict of the
linearised loop, both from gfm_va. Writes DIR/destab_ap1.png and .svg.
Headless: MPLBACKEND=Agg.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib.pyplot as plt

import gfm_va

REPO = Path(__file__).resolve().parents[2]
SCENARIO = REPO / "params" / "scenarios" / "sim-conv-ff-step.toml"
T_STEP_S = 4.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("out"), help="output directory (default: out)")
    ap.add_argument("--show", action="store_true", help="also open a window")
    args = ap.parse_args()

    run = gfm_va.run(SCENARIO)
    c = run.columns
    after = [s for s in run.summary["segments"] if s["t_start_s"] >= T_STEP_S - 1e-9]
    osc = after[-1] if after else None
    eig = {case["f_ff_hz"]: case["eigen"] for case in gfm_va.stability(SCENARIO)["cases"]}

    fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex="col", constrained_layout=True)
    t = c["t_s"]
    # (b): the last 0.1 s before the step up to where the oscillation grows large
    zoom = (t >= T_STEP_S - 0.05) & (t <= min(t[-1], T_STEP_S + 0.6))
    for col, mask in enumerate((slice(None), zoom)):
        ax_i, ax_v = axes[0, col], axes[1, col]
        ax_i.plot(t[mask], c["i_d_pu"][mask], label="$i_d$")
        ax_i.plot(t[mask], c["i_q_pu"][mask], label="$i_q$")
        ax_v.plot(t[mask], c["v_d_pu"][mask], label="$v_d$")
        ax_v.plot(t[mask], c["v_q_pu"][mask], label="$v_q$")
        ax_i.set_ylabel("current [pu]")
        ax_v.set_ylabel("PCC voltage [pu]")
        ax_v.set_xlabel("t [s]")
        for ax in (ax_i, ax_v):
            ax.axvline(T_STEP_S, color="0.5", ls="--", lw=0.8)
            ax.grid(alpha=0.3)
            ax.legend(loc="upper left", fontsize=8)
    axes[0, 0].set_title("(a) conventional VA, $f_{ff}$ 50 Hz $\\to$ 1500 Hz at 4 s")
    title_b = "(b) zoom"
    if osc and osc["detected"]:
        title_b += f": {osc['dominant_hz']:.1f} Hz in dq, growth {osc['growth_per_s']:+.2f} 1/s"
    e = eig.get(1500.0)
    if e:
        title_b += f"\neigenvalues after the step: max |z| = {e['max_abs_z']:.5f} at {e['f_hz']:.1f} Hz"
    axes[0, 1].set_title(title_b, fontsize=10)

    args.out.mkdir(parents=True, exist_ok=True)
    for ext in ("png", "svg"):
        fig.savefig(args.out / f"destab_ap1.{ext}", dpi=120)
    print(f"wrote {args.out / 'destab_ap1.png'} and .svg "
          f"({len(t)} samples, simulated in {run.summary['wall_s']:.2f} s)")
    if args.show:
        plt.show()


if __name__ == "__main__":
    main()

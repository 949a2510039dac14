#!/usr/bin/env python3
"""Velocity-error budget of a bench_vio_accuracy --trace CSV (diagnosis, stdlib only).

Splits the engine's velocity error along one world axis into what the feature updates changed
(their summed dv) and what propagation made of the engine's acceleration error (attitude and
accel bias against the truth, integrated), so a drift can be told from a pull of the updates.

  python3 bench/vio_accuracy/trace_budget.py TRACE.csv [--axis x] [--every 2.0] [--until 40]
"""

import argparse
import csv
import sys


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trace", help="PREFIX_<seq>_seed<N>.csv written by --trace")
    parser.add_argument("--axis", choices="xyz", default="x", help="world axis (default x)")
    parser.add_argument("--every", type=float, default=2.0, help="print every S seconds")
    parser.add_argument("--until", type=float, default=float("inf"), help="stop at S seconds")
    args = parser.parse_args()
    a = args.axis
    with open(args.trace, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    needed = {"t_s", "v" + a, "ev" + a, "dvu" + a, "aerr" + a, "tiltx", "tilty", "p" + a}
    if not rows or not needed.issubset(rows[0]):
        print(f"{args.trace}: not a trace with the columns {sorted(needed)}", file=sys.stderr)
        return 1
    print(f"{'t_s':>6} {'v':>7} {'v_err':>7} {'upd_dv':>7} {'int_aerr':>8} {'aerr':>8} "
          f"{'tilt_x':>7} {'tilt_y':>7} {'p_err':>7}   [m/s, m/s², mrad, m]")
    upd = 0.0
    integral = 0.0
    window = []
    t_prev = None
    next_print = 0.0
    for r in rows:
        t = float(r["t_s"])
        if t > args.until:
            break
        upd += float(r["dvu" + a])
        acc = float(r["aerr" + a])
        if t_prev is not None:
            integral += acc * (t - t_prev)
        t_prev = t
        window.append(acc)
        if t >= next_print:
            mean_acc = sum(window) / len(window)
            window.clear()
            next_print = t + args.every
            print(f"{t:6.1f} {float(r['v' + a]):7.3f} {float(r['ev' + a]) - float(r['v' + a]):+7.3f} "
                  f"{upd:+7.3f} {integral:+8.3f} {mean_acc:+8.4f} "
                  f"{1e3 * float(r['tiltx']):+7.2f} {1e3 * float(r['tilty']):+7.2f} "
                  f"{float(r['e' + a]) - float(r['p' + a]):+7.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``identify``: fit k_p, k_s, c_b, c_p, c_s to zero-current drop-test bags.

    identify --bags runs/drops/drop_0.100 runs/drops/drop_0.200 --out runs/fit [--start p.yaml]

Reads joint_states (measured positions) and robot_parameters from each bag, fits the hybrid
simulator to the positions (hopper_planning.identification), and writes ``fit.json`` (values,
95 % confidence half-widths, residuals), ``fitted.yaml`` (a complete parameter file) and
``fit.png`` (measured against fitted body height). ``--start`` gives the starting values (e.g.
the manufacturer's stiffnesses); by default the bag's own parameters.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import yaml
from rosbags.rosbag2 import Reader

from hopper_description.model import JOINT_NAMES
from hopper_description.parameters import load_params
from hopper_planning.identification import FITTED, Drop, fit_drops
from hopper_ros.ros_conversions import params_from_msg

from .analyze_bag import BagError, stamp
from .record import hopper_typestore


def read_drop(path: Path):
    ts = hopper_typestore()
    t, pos, par = [], [], None
    try:
        with Reader(path) as rd:
            for c, _t, raw in rd.messages():
                if c.topic == "/joint_states":
                    m = ts.deserialize_cdr(raw, c.msgtype)
                    idx = [list(m.name).index(j) for j in JOINT_NAMES]
                    t.append(stamp(m.header))
                    pos.append([m.position[i] for i in idx])
                elif c.topic == "/robot_parameters":
                    par = ts.deserialize_cdr(raw, c.msgtype)
    except Exception as e:
        raise BagError(f"{path}: not a readable drop-test bag ({type(e).__name__}: {e})") from e
    if not t or par is None:
        raise BagError(f"{path}: needs /joint_states and /robot_parameters")
    t, pos = np.array(t), np.array(pos)
    keep = np.concatenate([[True], np.diff(t) > 0])  # drop the lockstep resends
    return Drop(t[keep] - t[0], pos[keep]), par


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="identify", description=__doc__.split("\n\n")[0])
    ap.add_argument("--bags", type=Path, nargs="+", required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--start", type=Path, help="YAML parameter file with the starting values")
    a = ap.parse_args(argv)
    try:
        drops, pars = zip(*(read_drop(b) for b in a.bags), strict=True)
    except BagError as e:
        print(f"identify: {e}", file=sys.stderr)
        return 2
    from types import SimpleNamespace

    msg = pars[0]
    nominal = params_from_msg(
        SimpleNamespace(**{k: getattr(msg, k) for k in dir(msg) if not k.startswith("_")})
    )
    start_p = load_params(a.start) if a.start else nominal
    start = {n: getattr(start_p, n) for n in FITTED}
    r = fit_drops(nominal, list(drops), start)
    a.out.mkdir(parents=True, exist_ok=True)
    report = {
        "values": r.values,
        "ci95_half_width": r.ci95,
        "start": start,
        "rms_residual_body_m": r.rms_residual_m,
        "cost": r.cost,
        "nfev": r.nfev,
        "success": r.success,
        "bags": [str(b) for b in a.bags],
    }
    (a.out / "fit.json").write_text(json.dumps(report, indent=1))
    (a.out / "fitted.yaml").write_text(
        "# Fitted by identify from zero-current drop tests: "
        + ", ".join(map(str, a.bags))
        + "\n"
        + yaml.safe_dump(r.params.as_dict(), sort_keys=False)
    )
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4))
    for d, s in zip(drops, r.simulated, strict=True):
        ax.plot(d.t, d.pos[:, 0], ".", ms=1, alpha=0.4)
        ax.plot(d.t, s[:, 0], lw=1)
    ax.set(
        xlabel="time since release [s]",
        ylabel="$z_b$ [m]",
        title="drop tests: measured (dots) and fitted simulation",
    )
    fig.tight_layout()
    fig.savefig(a.out / "fit.png", dpi=110)
    plt.close(fig)
    for n in r.values:
        print(f"identify: {n} = {r.values[n]:.4g} +- {r.ci95[n]:.2g} (start {start[n]:.4g})")
    print(f"identify: rms body-height residual {1e6 * r.rms_residual_m:.1f} um; wrote {a.out}")
    return 0 if r.success else 1


if __name__ == "__main__":
    sys.exit(main())

"""``params``: print the parameter table, or validate a parameter file.

params table                 # Markdown table: name, unit, default, min, max, description
params check my_robot.yaml   # exit 0 if valid, else the error (field, value, range), exit 2
params show double           # the shipped set, with its hash
params urdf double > h.urdf  # the robot as URDF (also: params urdf --file my_robot.yaml)
"""

from __future__ import annotations

import argparse
import sys

from .parameters import ParameterError, default_params, load_params, table_markdown


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="params", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("table")
    c = sub.add_parser("check")
    c.add_argument("file")
    s = sub.add_parser("show")
    s.add_argument("model", choices=("double", "single"))
    u = sub.add_parser("urdf")
    u.add_argument("model", nargs="?", choices=("double", "single"), default="double")
    u.add_argument("--file", help="a parameter file instead of the shipped set")
    a = ap.parse_args(argv)
    if a.cmd == "urdf":
        from .urdf import urdf_of

        try:
            p = load_params(a.file) if a.file else default_params(a.model)
        except ParameterError as e:
            print(f"params: {e}", file=sys.stderr)
            return 2
        print(urdf_of(p), end="")
        return 0
    if a.cmd == "table":
        print(table_markdown())
        return 0
    try:
        p = load_params(a.file) if a.cmd == "check" else default_params(a.model)
    except ParameterError as e:
        print(f"params: {e}", file=sys.stderr)
        return 2
    if a.cmd == "check":
        print(f"params: {a.file} is valid ({p.model}, hash {p.hash})")
    else:
        for k, v in p.as_dict().items():
            print(f"{k}: {v}")
        print(f"# hash {p.hash}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The exoskeleton's URDF, from its model file: ``python -m hydroexo_control.urdf > hydroexo.urdf``.

    python -m hydroexo_control.urdf [--model config/exoskeleton.yaml] [--name hydroexo]

The same description the monitor publishes latched on /robot_description and writes in every bag
(frames, joints and cylinders: :mod:`hydroexo_control.visual.urdf`).
"""
from __future__ import annotations

import argparse
import sys

from hydroexo_sim.config import ConfigError
from hydroexo_sim.model import ExoParams

from .exit_codes import ExitCode
from .visual import urdf_xml


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hydroexo_control.urdf", description=__doc__.splitlines()[0])
    ap.add_argument("--model", help="model file (default: the shipped config/exoskeleton.yaml)")
    ap.add_argument("--name", default="hydroexo", help="the robot's name in the URDF")
    args = ap.parse_args(argv)
    try:
        params = ExoParams.from_yaml(args.model) if args.model else ExoParams.default()
    except (ConfigError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return int(ExitCode.CONFIG)
    sys.stdout.write(urdf_xml(params, args.name))
    return int(ExitCode.OK)


if __name__ == "__main__":
    sys.exit(main())

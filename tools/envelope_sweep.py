"""Which user scenarios run to their end: a grid of squat amplitudes, speeds and joint torque
disturbances, every controller pair, 20 s each (the README's "reasonable scenarios").

    .venv/bin/python tools/envelope_sweep.py [--duration 20] [--jobs 2] [--flow-law orifice] > envelope.txt

One line per run: amplitude [rad], ω [rad/s], disturbance [N m], pair, how far it ran, the fault,
peak |u|, peak pressure. Built with the experiments' own scenario and run code.
"""
from __future__ import annotations

import argparse
import dataclasses
import itertools
import math
from concurrent.futures import ProcessPoolExecutor

from hydroexo_control.experiments import RunSpec, load_scenario, simulate
from hydroexo_sim.model import ExoModel
from hydroexo_sim.signals import Disturbance, JointSinusoid

AMPLITUDES = (0.1, 0.15, 0.2, 0.25, 0.3)
OMEGAS = (math.pi / 2, 2.3, math.pi)
DISTURBANCES = (0.0, 5.0)  # joint torque: offset (d, -d, d) + amplitude d at 1.3 Hz
PAIRS = (("farc", "c1"), ("farc", "c2"), ("farc", "c3"), ("fdrc", "c2"))


def one(args):
    amp, omega, dist, (hl, ll), duration, flow_law = args
    base = load_scenario("set3")
    traj = JointSinusoid(amplitude=(amp,) * 3, omega=omega)
    d2 = Disturbance(offset=(dist, -dist, dist), amplitude=(dist,) * 3, frequency_hz=1.3)
    sc = dataclasses.replace(base, trajectory=traj, duration=duration,
                             disturbances=dict(base.disturbances) | {"d2": d2})
    model = ExoModel(dataclasses.replace(ExoModel.default().params, flow_law=flow_law))
    r = simulate(sc, RunSpec(f"{hl.upper()}+{ll.upper()}", hl, ll), nominal=model)
    m = r.metrics
    return (amp, omega, dist, m["label"], m["duration_s"], m["stable"], m["fault"] or "", max(m["u_peak"]),
            m["hydraulics"]["max_pressure_Pa"], m["hydraulics"]["relief_openings"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--flow-law", default="orifice")
    a = ap.parse_args()
    grid = [(amp, om, d, pair, a.duration, a.flow_law)
            for amp, om, d, pair in itertools.product(AMPLITUDES, OMEGAS, DISTURBANCES, PAIRS)]
    with ProcessPoolExecutor(a.jobs) as pool:
        for row in pool.map(one, grid):
            amp, om, d, label, dur, ok, fault, u, pmax, relief = row
            print(f"amp {amp:4.2f} omega {om:5.3f} d2 {d:3.0f} {label:8s} ran {dur:6.2f} s stable {ok!s:5} "
                  f"u_peak {u:5.2f} V p_max {pmax * 1e-6:6.2f} MPa relief {relief:3d}  {fault}", flush=True)


if __name__ == "__main__":
    main()

"""The plant's valve hydraulics (MODEL.md §4): the orifice law, relief and check valves, the volume
balance, the hydraulic report, and eq. (1) as written for comparison."""
import dataclasses

import casadi as ca
import numpy as np
import pytest

from hydroexo_sim import HydraulicExoPlant, PlantDisturbances
from hydroexo_sim.model import ExoModel
from hydroexo_sim.model import equations as eq
from hydroexo_sim.signals import Disturbance, HumanMotion, JointSinusoid

STILL = JointSinusoid(amplitude=(0.0, 0.0, 0.0))


def _flows(p, law):
    u, p1, p2 = ca.SX.sym("u", 3), ca.SX.sym("p1", 3), ca.SX.sym("p2", 3)
    out = eq.valve_flows(p, u, p1, p2) if law == "paper" else eq.orifice_flows(p, u, p1, p2)
    f = ca.Function("flows", [u, p1, p2], list(out))
    return lambda *a: [np.asarray(x).ravel() for x in f(*a)]


def test_the_orifice_law_is_eq1_between_tank_and_supply(model):
    p = model.params
    paper, orifice = _flows(p, "paper"), _flows(p, "orifice")
    rng = np.random.default_rng(3)
    for _ in range(200):
        u = rng.uniform(-10, 10, 3)
        p1, p2 = rng.uniform(p.Pr, p.Ps, 3), rng.uniform(p.Pr, p.Ps, 3)
        for a, b in zip(paper(u, p1, p2), orifice(u, p1, p2)):
            np.testing.assert_allclose(b, a, rtol=1e-14, atol=0)


@pytest.mark.parametrize("u,p1,p2,expect", [
    # u > 0: supply -> chamber 1, chamber 2 -> tank. Chamber 1 above supply pushes oil back to supply.
    (5.0, 5.2e7, 2e7, ("Q1 < 0", "Q2 > 0")),
    # u > 0 with chamber 2 below tank: oil comes in from the tank (Q2 = out of chamber 2 < 0)
    (5.0, 2e7, 0.5e5, ("Q1 > 0", "Q2 < 0")),
    # u < 0: chamber 2 <- supply, chamber 1 -> tank. Chamber 2 above supply pushes oil back to supply.
    (-5.0, 2e7, 5.2e7, ("Q1 < 0", "Q2 > 0")),
    # u < 0 with chamber 1 below tank: oil comes in from the tank
    (-5.0, 0.5e5, 2e7, ("Q1 > 0", "Q2 < 0")),
])
def test_the_orifice_flow_follows_the_pressure_drop_where_eq1_would_not(model, u, p1, p2, expect):
    """Outside [P_r, P_s] the orifice flow reverses (magnitude k·|u|·sqrt|ΔP|); eq. (1) as written
    keeps the sign of u, which pumps a chamber past supply."""
    p = model.params
    paper, orifice = _flows(p, "paper"), _flows(p, "orifice")
    args = (np.full(3, u), np.full(3, p1), np.full(3, p2))
    q1, q2 = orifice(*args)
    e1, e2 = paper(*args)
    got = {"Q1 < 0": q1 < 0, "Q1 > 0": q1 > 0, "Q2 < 0": q2 < 0, "Q2 > 0": q2 > 0}
    assert all(got[e].all() for e in expect), (q1, q2)
    np.testing.assert_allclose(np.abs(q1), np.abs(e1), rtol=1e-14)  # same magnitude, the sign is the difference
    np.testing.assert_allclose(np.abs(q2), np.abs(e2), rtol=1e-14)
    assert (np.sign(e1) == np.sign(u)).all() and (np.sign(e2) == np.sign(u)).all()


def _pushed_knee(model, push_N_m, p1_knee=0.4e6, p2_knee=52.0e6, control_period=1e-3):
    """A plant with the valves closed (u = 0), the knee's rod chamber just below P_crack, its piston
    chamber near tank pressure, and a torque ``push_N_m`` on the knee beyond what holds it (the human
    pushing the leg into flexion, which compresses chamber 2 and expands chamber 1)."""
    p = model.params
    q0 = STILL(0.0)
    p2 = np.array([0.4 * p.Ps, p2_knee, 0.4 * p.Ps])
    p1 = model.static_chamber1_pressure(q0, p2)
    p1[1] = p1_knee
    holding = model.actuator_torque(q0, p1, p2) - model.gravity(q0)  # M q̈ = τ_act − G − D̃2 (+ ...)
    d2 = holding - np.array([0.0, push_N_m, 0.0])
    plant = HydraulicExoPlant(model, HumanMotion(STILL, model), control_period=control_period,
                              disturbances=PlantDisturbances(d2=Disturbance(offset=tuple(d2))))
    plant.reset(q0)
    plant.set_state(0.0, q0, np.zeros(3), p1, p2)
    return plant


def test_a_closed_valve_pushed_past_its_load_is_held_at_the_crack_pressure(model):
    """Valve closed, the leg pushed: the compressed chamber sits at P_crack + Q/k_rv (the relief
    valve passes the piston's flow Q = A2 h q̇), the expanding one at P_r − Q/k_cv (the check valve
    feeds it) — the quasi-static valve equations, to within 2 kPa for the small rod chamber and
    30 kPa for the piston chamber (5 times its volume, whose own compression lags), while the knee
    moves up to ≈ 1 rad/s; with (1) as written there is no such limit."""
    p = model.params
    plant = _pushed_knee(model, push_N_m=20.0)
    rows = []
    for _ in range(400):
        plant.step(np.zeros(3))
        s = plant.state
        h = model.moment_arm(s["q"])[1]
        flow = max(0.0, s["qd"][1]) * h  # m^3/s per m^2 of piston
        rows.append((s["qd"][1], s["p2"][1], p.P_crack + p.A2[1] * flow / p.k_relief,
                     s["p1"][1], p.Pr - p.A1[1] * flow / p.k_check))
    qd, p2, hold, p1, floor = np.array(rows).T
    open_ = plant.hydraulic_events()
    assert qd.max() > 0.5, "the push should move the knee"
    late = slice(100, None)  # after the valves opened (≈ 40 ms)
    np.testing.assert_allclose(p2[late], hold[late], atol=2e3)
    np.testing.assert_allclose(p1[late], floor[late], atol=3e4)  # big chamber: its compression lags more
    flow_max = qd.max() * model.moment_arm(plant.state["q"])[1] * 1.05  # the arm changes by < 5 % here
    assert p2.max() < p.P_crack + p.A2[1] * flow_max / p.k_relief + 2e3  # ≈ P_crack: +0.1 MPa at 1.5 rad/s
    assert p1.min() > p.Pr - p.A1[1] * flow_max / p.k_check - 3e4       # ≈ P_r: −0.25 MPa at 1.5 rad/s
    assert open_["relief_openings"][4] == 1 and open_["relief_volume_m3"][4] > 1e-6
    assert open_["check_openings"][1] == 1 and open_["check_volume_m3"][1] > 1e-6
    assert open_["relief_openings"].sum() == 1 and open_["check_openings"].sum() == 1  # only those two

    literal = _pushed_knee(ExoModel(dataclasses.replace(p, flow_law="paper_eq1")), push_N_m=20.0)
    for _ in range(400):
        literal.step(np.zeros(3))
    ev = literal.hydraulic_events()
    assert ev["relief_openings"].sum() == 0 and ev["relief_volume_m3"].sum() == 0.0
    assert ev["p_max_Pa"][4] > p.P_crack + 0.5e6 or ev["p_min_Pa"][1] < p.Pr - 0.5e6


def _balance(model, plant, steps, u_of_t):
    """Per chamber: volume in through the valves (servo, check, relief) against the change of the
    chamber's volume plus its compressed oil, ∫ V/β_e dP (trapezoid over the samples)."""
    p = model.params
    V, P = [], []

    def sample():
        s = plant.state
        V1, V2 = model.chamber_volumes(s["q"])
        V.append(np.concatenate([V1, V2]))
        P.append(np.concatenate([s["p1"], s["p2"]]))

    sample()
    for _ in range(steps):
        plant.step(u_of_t(plant.t))
        sample()
    V, P = np.array(V), np.array(P)
    ev = plant.hydraulic_events()
    inflow = ev["valve_volume_m3"] + ev["check_volume_m3"] - ev["relief_volume_m3"]
    compressed = np.sum(0.5 * (V[1:] + V[:-1]) / p.beta_e * np.diff(P, axis=0), axis=0)
    return inflow, V[-1] - V[0] + compressed, ev


def test_the_volume_balance_of_every_chamber_closes_with_relief_and_check_valves(model):
    plant = _pushed_knee(model, push_N_m=20.0, control_period=2e-4)
    inflow, stored, ev = _balance(model, plant, 2000, lambda t: np.zeros(3))
    assert ev["relief_volume_m3"][4] > 1e-6 and ev["check_volume_m3"][1] > 1e-6
    scale = np.abs(inflow).max()
    np.testing.assert_allclose(stored, inflow, rtol=0, atol=1e-5 * scale)


def test_the_volume_balance_closes_with_the_servo_valve_open(model):
    """Open loop, a sinusoidal valve input on each joint: the metering edges' volumes, integrated
    with the state, balance each chamber's volume and compression."""
    plant = HydraulicExoPlant(model, HumanMotion(STILL, model), control_period=2e-4)
    plant.reset(STILL(0.0))
    inflow, stored, ev = _balance(model, plant, 2500, lambda t: 0.3 * np.sin(2 * np.pi * 2.0 * t + np.arange(3)))
    assert np.abs(ev["valve_volume_m3"]).min() > 1e-7
    scale = np.abs(inflow).max()
    np.testing.assert_allclose(stored, inflow, rtol=0, atol=1e-5 * scale)


def test_the_hydraulic_report_counts_openings_and_extremes(model):
    plant = _pushed_knee(model, push_N_m=20.0)
    for _ in range(300):
        plant.step(np.zeros(3))
    ev = plant.hydraulic_events()
    assert ev["p_max_Pa"][4] > model.params.P_crack and ev["p_min_Pa"][4] == pytest.approx(52.0e6)
    assert ev["time_above_supply_s"][4] == pytest.approx(0.3, abs=1e-9)  # it started above P_s
    assert 0.2 < ev["relief_open_s"][4] < 0.3
    assert plant.relief_open[4] and plant.relief_open.sum() == 1
    from hydroexo_control.runs.metrics import hydraulics_metrics

    h = hydraulics_metrics(ev, model.params)
    assert h["relief_openings"] == 1 and h["per_chamber"]["knee"]["chamber2"]["relief_openings"] == 1
    assert h["max_pressure_Pa"] == ev["p_max_Pa"].max() and h["flow_law"] == "orifice"


def test_pressures_outside_tank_and_supply_are_no_fault(model):
    """MODEL.md §4: a pressure above P_s or below P_r is reported, not fatal."""
    plant = HydraulicExoPlant(model, HumanMotion(STILL, model))
    plant.reset(STILL(0.0))
    q = plant.state["q"]
    p2 = np.array([5.1e7, 5.3e7, -1e4])
    plant.set_state(0.0, q, np.zeros(3), model.static_chamber1_pressure(q, p2), p2)  # in torque balance
    for _ in range(50):
        plant.step(np.zeros(3))
    assert plant.fault is None
    p2 = plant.state["p2"]
    assert p2[1] < 5.3e7 and p2[2] > -1e4  # the relief valve bleeds, the check valve feeds

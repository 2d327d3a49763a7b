"""The plant simulator: start state, integration accuracy, measurements, faults (MODEL.md §4, §7)."""
import dataclasses
import math

import numpy as np
import pytest

from hydroexo_sim import HydraulicExoPlant, MeasurementNoise, PlantDisturbances, PlantFault
from hydroexo_sim.model import ExoModel
from hydroexo_sim.signals import Disturbance, HumanMotion, JointSinusoid


def make_plant(model, trajectory=JointSinusoid(), **kw):
    plant = HydraulicExoPlant(model, HumanMotion(trajectory, model), **kw)
    plant.reset(trajectory(0.0))
    return plant


def test_start_state_is_static_balance(model):
    still = JointSinusoid(amplitude=(0.0, 0.0, 0.0))
    plant = make_plant(model, still)
    s0 = plant.state
    np.testing.assert_allclose(s0["p2"], 0.4 * model.params.Ps)
    np.testing.assert_allclose(model.actuator_torque(s0["q"], s0["p1"], s0["p2"]), model.gravity(s0["q"]), rtol=1e-12)
    np.testing.assert_allclose(plant.measure().f_hm, 0.0, atol=1e-9)  # x_e(0) = x_h(0)
    for _ in range(1000):
        plant.step(np.zeros(3))
    s1 = plant.state
    np.testing.assert_allclose(s1["q"], s0["q"], atol=1e-9)
    np.testing.assert_allclose(s1["qd"], 0.0, atol=1e-8)
    np.testing.assert_allclose(s1["p1"], s0["p1"], rtol=1e-9)
    assert plant.t == pytest.approx(1.0, abs=1e-12)


def test_halving_the_step_changes_the_20s_result_negligibly(model):
    """Valves closed, the human drives the machine through the interface for 20 s: with these
    mounts the locked cylinders are soft (≈ 500 N m/rad at the ankle), so the legs swing by tenths
    of a radian — a demanding stimulus. The closed-loop version is in test_experiments."""
    traj = JointSinusoid()
    finals = []
    for substeps in (4, 8):
        plant = make_plant(model, traj, substeps=substeps)
        worst_force = 0.0
        for _ in range(20000):
            m = plant.measure()
            worst_force = max(worst_force, abs(m.f_hm[0]))
            plant.step(np.zeros(3))
        finals.append((plant.state, worst_force))
    (a, fa), (b, fb) = finals
    assert fa > 10.0, "the run should load the interface (not a trivial rest)"
    np.testing.assert_allclose(a["q"], b["q"], atol=1e-10)
    np.testing.assert_allclose(a["qd"], b["qd"], atol=1e-9)
    np.testing.assert_allclose(a["p1"], b["p1"], rtol=1e-10)
    np.testing.assert_allclose(a["p2"], b["p2"], rtol=1e-10)


def test_human_ahead_pushes_the_exoskeleton(model):
    """With valves closed, the interface spring pulls the back plate towards the human (sign of F_hm)."""
    plant = make_plant(model)
    x_h = model.contact_pose(JointSinusoid()(0.0)) + np.array([0.02, 0.0, 0.0])
    plant.human = lambda t: x_h
    f = plant.measure().f_hm
    np.testing.assert_allclose(f, [500.0 * 0.02, 0, 0], atol=1e-9)
    x0 = model.contact_pose(plant.state["q"])[0]
    for _ in range(200):
        plant.step(np.zeros(3))
    assert model.contact_pose(plant.state["q"])[0] > x0


def test_disturbance_and_noise_options(model):
    plant = make_plant(model, disturbances=PlantDisturbances(d1=Disturbance(offset=(3.0, -2.0, 0.5))))
    np.testing.assert_allclose(plant.measure().f_hm, [3.0, -2.0, 0.5], atol=1e-9)
    noisy = [make_plant(model, noise=MeasurementNoise(q_rad=1e-3, seed=7)).measure().q for _ in range(2)]
    np.testing.assert_array_equal(noisy[0], noisy[1])  # seeded: reproducible
    clean = make_plant(model).measure().q
    assert 1e-5 < np.abs(noisy[0] - clean).max() < 1e-2


def test_valve_command_saturates(model):
    plant = make_plant(model)
    plant.step(np.array([50.0, -50.0, 3.0]))
    np.testing.assert_array_equal(plant.last_command, [10.0, -10.0, 3.0])


@pytest.mark.parametrize("field,index,value,cause", [
    ("q", 1, -0.1, "knee angle"),
    ("q", 1, 3.2, "knee angle"),
    ("qd", 0, math.nan, "not finite"),
])
def test_non_physical_state_is_a_fault(model, field, index, value, cause):
    plant = make_plant(model)
    s = plant.state
    s[field][index] = value
    with pytest.raises(PlantFault, match=cause) as err:
        plant.set_state(1.5, **s)
    assert err.value.t == 1.5 and "q" in err.value.state
    with pytest.raises(PlantFault):  # latched: it does not go on silently
        plant.step(np.zeros(3))


def test_chamber_volume_fault(model):
    tiny = ExoModel(dataclasses.replace(model.params, Vh2=np.array([2.0e-5, 2.0e-6, 8.4e-5])))
    plant = HydraulicExoPlant(tiny, HumanMotion(JointSinusoid(), tiny))
    with pytest.raises(PlantFault, match="chamber volume V2 of joint 1"):
        plant.reset(JointSinusoid()(0.0))


def test_a_runaway_valve_ends_in_a_workspace_fault_with_a_one_line_cause(model):
    """The ankle's valve held fully open, open loop: the leg collapses until the knee leaves (0, π);
    the plant stops there. The message is one line; the state is in .state and .details()."""
    plant = make_plant(model)
    with pytest.raises(PlantFault) as err:
        for _ in range(5000):
            plant.step(np.array([10.0, 0.0, 0.0]))
    assert "knee angle" in err.value.cause and plant.fault is err.value
    assert str(err.value).startswith("plant fault at t = ") and "q=" not in str(err.value) and len(str(err.value)) < 120
    assert "q=" in err.value.details() and set(err.value.state) == {"q", "qd", "p1", "p2"}


def test_bad_command_is_a_fault(model):
    plant = make_plant(model)
    with pytest.raises(PlantFault, match="valve command"):
        plant.step(np.array([np.nan, 0, 0]))


def test_human_motion_samples_are_the_model_contact_poses(model):
    """HumanMotion.sample goes through ExoModel.contact_poses, a compiled map in fixed-size chunks:
    the same numbers as contact_pose one posture at a time, for any count of times (a partial
    chunk, several, exactly one)."""
    from hydroexo_sim.model.exo_model import _POSE_CHUNK

    human = HumanMotion(JointSinusoid(), model)
    for n in (1, 7, _POSE_CHUNK, 2 * _POSE_CHUNK + 5):
        times = np.linspace(0.0, 3.0, n)
        expected = np.column_stack([model.contact_pose(q) for q in human.trajectory.sample(times).T])
        got = human.sample(times)
        assert got.shape == (3, n)
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-14)  # C against the VM: equal here


def test_the_steps_compiled_state_test_accepts_exactly_what_check_accepts(model):
    """After a step, _check runs only if the compiled test (_physical) fails: both must agree, on
    the workspace bounds and off them, for V2 ≤ 0 too; pressures outside [0, P_s] pass both
    (MODEL.md §4: reported, not a fault)."""
    import casadi as ca

    from hydroexo_sim import plant as plant_module
    from hydroexo_sim.model import equations as eq

    tiny = ExoModel(dataclasses.replace(model.params, Vh2=np.array([2.0e-5, 2.0e-6, 8.4e-5])))
    for m in (model, tiny):
        p = m.params
        x = ca.SX.sym("x", 12)
        V1, V2 = eq.chamber_volumes(p, x[0:3])
        physical = ca.Function("physical", [x], [plant_module._physical(p, x, V1, V2, eq.moment_arm(p, x[0:3]))])
        plant = HydraulicExoPlant(m, HumanMotion(JointSinusoid(), m))
        q0 = JointSinusoid()(0.0)
        base = np.concatenate([q0, np.zeros(3), m.static_chamber1_pressure(q0, np.full(3, 0.4 * p.Ps)),
                               np.full(3, 0.4 * p.Ps)])
        edits = [(None, None), (6, p.Ps), (11, 0.0), (6, np.nextafter(p.Ps, np.inf)), (11, -1e-300), (1, 0.0),
                 (1, math.pi), (1, 3.1), (3, math.nan), (4, math.inf), (0, -math.inf)]
        for i, value in edits:
            xs = base.copy()
            if i is not None:
                xs[i] = value
            try:
                plant.set_state(0.0, xs[0:3], xs[3:6], xs[6:9], xs[9:12])
                accepted = True
            except PlantFault:
                accepted = False
            assert float(physical(xs)) == float(accepted), (m, i, value)


def test_runtime_parameters_take_effect_without_a_new_compiled_step():
    """A study varies β_e, k_q, K, B, P_s, ... per run: they are inputs of the compiled step (one
    compilation per geometry; a new one took ≈ 4 s per machine). From rest with the valves open,
    the first step's pressure changes scale with β_e·k_q, and both machines share one step."""
    from dataclasses import replace

    from hydroexo_sim import plant as plant_module

    base = ExoModel.default()
    stiff = ExoModel(replace(base.params, beta_e=2.0 * base.params.beta_e, kq1=1.5 * base.params.kq1,
                             kq2=1.5 * base.params.kq2))
    assert plant_module._step_key(base.params) == plant_module._step_key(stiff.params)
    changes = []
    for model in (base, stiff):
        plant = make_plant(model, JointSinusoid(amplitude=(0.0, 0.0, 0.0)))
        p0 = plant.state["p1"].copy()
        plant.step(np.array([1.0, 1.0, 1.0]) * 1e-3)  # a tiny opening: the pressures barely move the joints
        changes.append(plant.state["p1"] - p0)
    np.testing.assert_allclose(changes[1] / changes[0], 3.0, rtol=0.05)


def test_the_sensors_read_state_plus_noise_with_pressures_clipped_to_the_sensor_range(model):
    """measure() (plant.measurement_expr, compiled) against the rule written out in numpy: each of
    [q, q̇, P1, P2, F_hm] plus its noise, drawn in noise_draws' order; a pressure sensor reads
    within [0, p_sensor_max]; F_hm = K (x_h − x_e) + D̃1 noise-free (interaction_wrench)."""
    p = model.params
    noise = MeasurementNoise(q_rad=1e-3, qd_rad_per_s=1e-2, pressure_Pa=0.3 * p.p_sensor_max, force_N=2.0,
                             torque_N_m=0.2, seed=11)
    d1 = Disturbance(offset=(3.0, -2.0, 0.5), amplitude=(1.0, 1.0, 0.1), frequency_hz=2.0)
    plant = make_plant(model, noise=noise, disturbances=PlantDisturbances(d1=d1))
    q = np.array([-2.2, 0.5, -0.3])
    # chambers near 0 and near the sensors' full scale, so that noise pushes readings past both ends
    plant.set_state(0.37, q, np.array([0.1, -0.2, 0.3]), np.array([0.02, 0.98, 0.5]) * p.p_sensor_max,
                    np.array([0.97, 0.03, 0.5]) * p.p_sensor_max)
    std = np.repeat([noise.q_rad, noise.qd_rad_per_s, noise.pressure_Pa, noise.pressure_Pa, 0.0], 3)
    std[12:15] = [noise.force_N, noise.force_N, noise.torque_N_m]
    clipped_low = clipped_high = 0
    for _ in range(40):
        rng = plant.noise_generator()
        x = np.concatenate(list(plant.state.values()))
        truth = plant.truth()
        f_hm = p.K * (truth.x_h - model.contact_pose(x[0:3])) + d1(plant.t)
        raw = np.concatenate([x, f_hm]) + std * rng.standard_normal(15)
        expected = raw.copy()
        expected[6:12] = np.clip(raw[6:12], 0.0, p.p_sensor_max)
        m = plant.measure()
        got = np.concatenate([m.q, m.qd, m.p1, m.p2, m.f_hm])
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(plant.interaction_wrench(), f_hm, rtol=1e-12, atol=1e-12)
        clipped_low += int(np.sum(raw[6:12] < 0))
        clipped_high += int(np.sum(raw[6:12] > p.p_sensor_max))
        plant.step(np.zeros(3))
    assert clipped_low > 5 and clipped_high > 5  # both ends of the range were exercised
    quiet = make_plant(model)
    quiet.set_state(0.0, q, np.zeros(3), np.full(3, 1.2 * p.p_sensor_max), np.full(3, -1.0))
    m = quiet.measure()  # without noise a reading is the state itself, not clipped (validation refuses it)
    np.testing.assert_array_equal(m.p1, np.full(3, 1.2 * p.p_sensor_max))
    np.testing.assert_array_equal(m.p2, np.full(3, -1.0))


def test_the_compiled_measurement_equals_its_casadi_graph(model, monkeypatch):
    from hydroexo_sim import plant as plant_module

    key = plant_module._step_key(model.params)
    native = plant_module._compiled_measurement(key)
    monkeypatch.setenv("HYDROEXO_CODEGEN", "0")
    vm = plant_module._compiled_measurement.__wrapped__(key)
    assert vm is not native
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = rng.uniform(-1, 1, native.nnz_in(0)) * 1e3
        x[plant_module._M_NOISY] = float(rng.integers(2))
        np.testing.assert_allclose(np.asarray(native(x)).ravel(), np.asarray(vm(x)).ravel(), rtol=1e-13, atol=1e-9)

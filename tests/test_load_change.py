"""Set4 as a load change (MODEL.md §7): the shank load attached mid-run, and how it is measured."""
import dataclasses

import numpy as np
import pytest

from hydroexo_control.experiments import RunSpec, load_scenario, simulate
from hydroexo_control.runs import build_plant, scenario_gains
from hydroexo_control.runs.metrics import load_change_metrics
from hydroexo_sim.config import ConfigError


def test_attaching_the_load_changes_beta1_and_beta5_only_and_keeps_the_motion_continuous(model):
    sc = dataclasses.replace(load_scenario("set4"), duration=1.0)
    spec = RunSpec("FARC+C3 load at 0.5 s", "farc", "c3", True, 0.5)
    plant = build_plant(sc, spec, scenario_gains(sc), model)
    loaded = model.with_shank_load(sc.load_mass, sc.load_at).beta
    np.testing.assert_array_equal(plant.beta, model.beta)
    before = None
    for k in range(1000):
        if k == 500:
            before = plant.state
        plant.step(np.zeros(3))
        if k == 499:
            np.testing.assert_array_equal(plant.beta, model.beta)  # the period [0.499, 0.5) is unloaded
        if k == 500:
            after = plant.state
            np.testing.assert_array_equal(plant.beta, loaded)  # [0.5, 0.501) carries the load
    changed = np.flatnonzero(loaded != model.beta)
    assert changed.tolist() == [0, 4]
    # no jump: one period's change at the attach time is as small as its neighbours'
    dq = np.abs(after["q"] - before["q"])
    assert dq.max() < 1e-3
    assert plant.fault is None


def test_a_load_change_run_equals_the_no_load_run_until_the_load_arrives_and_differs_after():
    sc = load_scenario("set4").with_duration(1.2)
    change = simulate(sc, RunSpec("FARC+C3 load at 0.6 s", "farc", "c3", True, 0.6))
    none = simulate(sc, RunSpec("FARC+C3 no-load", "farc", "c3", False))
    t = change.series["t"]
    pre, post = t <= 0.6 + 1e-9, t > 0.65
    np.testing.assert_array_equal(change.series["q"][pre], none.series["q"][pre])
    assert np.abs(change.series["q"][post] - none.series["q"][post]).max() > 1e-6
    # the observer sees the load: its β1, β5 move away from the nominal values only after it arrived
    nominal = change.metrics["theta_q_nominal"]
    theta_o = change.series["theta_o"]
    np.testing.assert_allclose(theta_o[pre][:, [0, 4]], none.series["theta_o"][pre][:, [0, 4]], rtol=0, atol=0)
    assert abs(theta_o[-1, 4] - nominal[4]) > abs(none.series["theta_o"][-1, 4] - nominal[4])


def test_the_load_change_measure_on_known_signals():
    """MODEL.md §7's measure, on forces made up to have known answers: a step of +20 % in F_x from
    the attach time that decays to nothing within 1 s, F_y unchanged, τ_z 50 % higher for good."""
    t = np.arange(0.0, 6.0, 1e-3)
    base = np.column_stack([100 + 10 * np.sin(3 * t), 10 + np.sin(2 * t), 5 + 0 * t])
    loaded = base.copy()
    after = t >= 2.0
    loaded[after, 0] *= 1 + 0.2 * np.clip(1 - (t[after] - 2.0), 0, None)
    loaded[after, 2] *= 1.5
    m = load_change_metrics({"t": t, "f": loaded}, {"t": t, "f": base}, 2.0)
    assert m["evaluable"]
    assert m["force_rms_after_change"][1] == pytest.approx(0.0, abs=1e-12)
    assert m["force_rms_after_change"][2] == pytest.approx(2.5, rel=1e-9)  # 5 N m -> 7.5 N m
    w = (t >= 2.0) & (t < 4.0)
    np.testing.assert_allclose(m["force_peak_after_change"], np.abs(loaded[w]).max(0) - np.abs(base[w]).max(0))
    assert m["force_peak_after_change"][0] > 5.0
    rec = m["recovery_time_s"]
    # F_x: the trailing 0.5 s RMS is within 10 % once the excess fell below ≈ 10 % and the window forgot it
    assert 0.5 < rec[0] < 1.0
    assert rec[1] == 0.0 and m["first_excursion_s"][1] is None
    assert rec[2] is None  # never back: not recovered
    short = load_change_metrics({"t": t[:2500], "f": loaded[:2500]}, {"t": t, "f": base}, 2.0)
    assert not short["evaluable"]


def test_set4_has_the_load_change_runs_and_their_measure(tmp_path):
    from hydroexo_control.experiments.__main__ import run_scenarios

    sc = load_scenario("set4")
    labels = [r.label for r in sc.runs]
    assert {"FARC+C1 load at 10 s", "FARC+C3 load at 10 s"} <= set(labels)
    short = dataclasses.replace(sc, duration=1.5, runs=tuple(
        dataclasses.replace(r, load_attach_at_s=0.5) if r.load_attach_at_s else r for r in sc.runs))
    (m,) = run_scenarios([short], tmp_path, jobs=1, plots=True)
    by = {r["label"]: r for r in m["runs"]}
    lc = by["FARC+C3 load at 10 s"]["load_change"]
    assert lc["evaluable"] and lc["reference_run"] == "FARC+C3 no-load" and lc["t_attach_s"] == 0.5
    assert len(lc["recovery_time_s"]) == 3 and len(lc["force_rms_after_change"]) == 3
    assert "load_change" not in by["FARC+C3"]  # loaded from the start: nothing changes mid-run
    assert "load attached at 10 s" in m["claim"]["evidence"]
    assert (tmp_path / "set4" / "forces.png").is_file() and (tmp_path / "set4" / "estimates.png").is_file()


def test_a_load_attach_time_without_a_load_is_a_clear_error(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text("name: x\nduration_s: 1\nreference: intent\n"
                 "runs: [{label: a, high_level: farc, low_level: c3, load_attach_at_s: 0.5}]\n")
    with pytest.raises(ConfigError, match=r"runs\[0\].load_attach_at_s: needs shank_load true"):
        load_scenario(f)
    f.write_text("name: x\nduration_s: 1\nreference: intent\nshank_load: {mass_kg: 1.0, attach_at_s: -2}\n"
                 "runs: [{label: a, high_level: farc, low_level: c3}]\n")
    with pytest.raises(ConfigError, match=r"shank_load.attach_at_s: must be >= 0"):
        load_scenario(f)

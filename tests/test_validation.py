"""validate_measurements: exactly the samples the rules allow pass, whatever form they come in
(its every-sample fast path and its naming slow path must agree)."""
import math

import numpy as np
import pytest

from hydroexo_control.validation import MeasurementError, _plainly_usable, validate_measurements
from hydroexo_sim.interfaces import Measurements
from hydroexo_sim.model import ExoModel

MODEL = ExoModel.default()
P_MAX = MODEL.params.p_sensor_max
NAMES = ("q", "qd", "p1", "p2", "f_hm")


def allowed(fields: dict, t: float, t_prev, model, pressures: bool) -> bool:
    """The rules, written out on plain numbers (the reference)."""
    names = NAMES if pressures else ("q", "qd", "f_hm")
    try:
        arrays = {n: np.asarray(fields[n], dtype=float) for n in names}
    except (TypeError, ValueError):
        return False
    if any(a.shape != (3,) for a in arrays.values()):
        return False
    if not math.isfinite(t) or (t_prev is not None and t < t_prev):
        return False
    if not all(math.isfinite(x) for a in arrays.values() for x in a):
        return False
    if pressures and not all(0.0 <= x <= P_MAX for n in ("p1", "p2") for x in arrays[n]):
        return False
    if model is not None:
        q = arrays["q"]
        if not 0.0 < q[1] < math.pi or any(h <= 0.0 for h in model.moment_arm(q)):
            return False
    return True


class Sub(np.ndarray):
    """An ndarray subclass (the fast path leaves it to the slow one)."""


def nominal() -> dict:
    return {"q": np.array([-2.2, 0.4, -0.2]), "qd": np.array([0.1, -0.2, 0.3]),
            "p1": np.full(3, 2.0e6), "p2": np.full(3, 1.0e6), "f_hm": np.array([5.0, -3.0, 0.5])}


def corrupt(rng: np.random.Generator, fields: dict) -> dict:
    """One or two random corruptions of one field each: bad numbers, shapes, types, postures."""
    for _ in range(rng.integers(1, 3)):
        name = NAMES[rng.integers(len(NAMES))]
        a = np.array(fields[name], dtype=float).ravel()
        if a.size != 3:  # corrupted already
            continue
        kind = rng.integers(11)
        i = rng.integers(3)
        if kind == 0:
            a[i] = rng.choice([np.nan, np.inf, -np.inf])
        elif kind == 1:
            a[i] = rng.choice([-1.0, P_MAX, P_MAX * (1 + 1e-12), 0.0, -0.0, P_MAX * 1.5])
        elif kind == 2:  # the knee at or past its limits, or a posture near a dead point
            fields["q"] = np.array([rng.uniform(-4, 1), rng.choice([0.0, math.pi, -0.1, 3.2, 1e-9]),
                                    rng.uniform(-3, 3)])
            continue
        elif kind == 3:  # any posture: some are outside the workspace (a moment arm <= 0)
            fields["q"] = rng.uniform([-4.0, 0.01, -3.0], [1.0, 3.1, 3.0])
            continue
        elif kind == 4:
            fields[name] = a[: rng.integers(0, 3)] if rng.random() < 0.5 else np.append(a, 1.0)
            continue
        elif kind == 5:
            fields[name] = a.tolist()  # a list, not an array: the slow path decides
            continue
        elif kind == 6:
            fields[name] = a.astype(np.float32)
            continue
        elif kind == 7:
            fields[name] = np.round(np.nan_to_num(a, posinf=9e6, neginf=-9e6)).astype(int)
            continue
        elif kind == 8:
            odd = (a.reshape(3, 1), np.array(a[0]), a > 0, a.view(Sub), a.astype(">f8"))  # shapes, dtypes, types
            fields[name] = odd[rng.integers(len(odd))]
            continue
        elif kind == 9:
            if np.size(fields["q"]) == 3:  # a knee at exactly -0.0
                fields["q"] = np.array([np.ravel(fields["q"])[0], -0.0, np.ravel(fields["q"])[2]], dtype=float)
            continue
        else:
            a[i] *= rng.uniform(-2, 2)
        fields[name] = a
    return fields


@pytest.mark.parametrize("pressures", [True, False])
@pytest.mark.parametrize("with_model", [True, False])
def test_exactly_the_samples_the_rules_allow_pass(pressures, with_model):
    rng = np.random.default_rng(7 + pressures + 2 * with_model)
    model = MODEL if with_model else None
    seen = {True: 0, False: 0}
    for _ in range(1500):
        fields = nominal() if rng.random() < 0.1 else corrupt(rng, nominal())
        t = float(rng.choice([1.0, 1.0, 1.0, np.nan, np.inf, 0.5]))
        t_prev = rng.choice([None, 0.9, 1.0, 1.2, np.nan])
        expected = allowed(fields, t, t_prev, model, pressures)
        m = Measurements(t, *(fields[n] for n in NAMES))
        names = NAMES if pressures else ("q", "qd", "f_hm")
        fast = _plainly_usable(m, names, P_MAX, t_prev, model, pressures)
        assert not fast or expected, (fields, t, t_prev)  # the fast path never lets a bad sample through
        if all(type(fields[n]) is np.ndarray and fields[n].dtype == np.float64 and fields[n].shape == (3,)
               for n in names):
            assert fast == expected, (fields, t, t_prev)  # and decides every plain sample itself
        try:
            validate_measurements(m, P_MAX, t_prev, model, pressures=pressures)
            got = True
        except MeasurementError:
            got = False
        assert got == expected, (fields, t, t_prev)
        seen[expected] += 1
    assert seen[True] > 100 and seen[False] > 500  # both outcomes were exercised


def test_a_refused_sample_names_the_culprit():
    f = nominal()
    f["p2"][1] = -5.0
    with pytest.raises(MeasurementError, match=r"p2 outside \[0"):
        validate_measurements(Measurements(1.0, *(f[n] for n in NAMES)), P_MAX, None, MODEL)
    f = nominal()
    f["qd"][0] = np.nan
    with pytest.raises(MeasurementError, match="qd is not finite"):
        validate_measurements(Measurements(1.0, *(f[n] for n in NAMES)), P_MAX, None, MODEL)
    f = nominal()
    f["q"] = np.array([-2.2, 3.2, -0.2])
    with pytest.raises(MeasurementError, match="knee q2"):
        validate_measurements(Measurements(1.0, *(f[n] for n in NAMES)), P_MAX, None, MODEL)
    with pytest.raises(MeasurementError, match="stamp went backwards"):
        validate_measurements(Measurements(1.0, *(nominal()[n] for n in NAMES)), P_MAX, 1.5, MODEL)

"""The C-compiled kernels compute exactly what the CasADi VM (the reference) computes."""
import casadi as ca
import numpy as np
import pytest

from hydroexo_control.controllers.arc import arc_kernel
from hydroexo_sim import plant as plant_module
from hydroexo_sim.model import ExoModel
from hydroexo_sim.model.codegen import BufferedFunction


def _random_inputs(f, rng, n=20):
    return [rng.uniform(-1, 1, f.nnz_in(0)) for _ in range(n)]


def test_compiled_arc_kernel_equals_the_vm():
    k = arc_kernel(ExoModel.default())
    assert k.kernel_packed is not k.kernel_packed_vm, "no C compiler found: the fast path is not exercised"
    rng = np.random.default_rng(3)
    base = np.zeros(k.kernel_packed_vm.nnz_in(0))
    for x in _random_inputs(k.kernel_packed_vm, rng):
        x = base + x
        x[12:18] = 2e7 + 1e6 * x[12:18]  # pressures in range
        ref = np.asarray(k.kernel_packed_vm(x)).ravel()
        np.testing.assert_allclose(k.kernel_fast(x), ref, rtol=1e-12, atol=1e-12)


def test_compiled_plant_step_equals_the_vm():
    m = ExoModel.default()
    f = plant_module._rk4_step_function(m, 4, 1e-3).expand()  # the VM, without common-subexpression elimination
    g = BufferedFunction(plant_module._compiled_step(plant_module._step_key(m.params), 4, 1e-3))  # what plants run
    rng = np.random.default_rng(4)
    for _ in range(20):
        x = np.zeros(f.nnz_in(0))
        x[0:3] = np.array([-2.0, 0.5, 0.0]) + rng.uniform(-0.2, 0.2, 3)
        x[3:6] = rng.normal(scale=0.3, size=3)
        x[6:12] = rng.uniform(5e6, 4e7, 6)
        x[12:15] = rng.uniform(-2, 2, 3)
        x[15:22] = m.beta * rng.uniform(0.9, 1.1, 7)
        x[plant_module._PARAMS] = plant_module.runtime_values(m.params) * rng.uniform(0.8, 1.2, plant_module._N_RUNTIME)
        start = plant_module._INPUT_HEAD
        head = start + plant_module.HydraulicEvents.SIZE  # the events accumulator starts at zero
        x[start:head] = plant_module.HydraulicEvents.initial(x[6:9], x[9:12])
        x[head:] = np.tile(np.r_[m.contact_pose(x[0:3]), np.zeros(12)], 9)
        np.testing.assert_allclose(g(x), np.asarray(f(x)).ravel(), rtol=1e-12, atol=1e-9)


def test_buffered_call_returns_a_copy():
    x = ca.SX.sym("x", 2)
    g = BufferedFunction(ca.Function("f", [x], [2 * x]))
    a = g(np.array([1.0, 2.0]))
    b = g(np.array([3.0, 4.0]))
    np.testing.assert_array_equal(a, [2.0, 4.0])
    np.testing.assert_array_equal(b, [6.0, 8.0])


def test_numpy_function_equals_the_casadi_call_for_every_model_function():
    """ExoModel calls its functions through NumpyFunction buffers; each output must be exactly the
    DM result, with matrices in the right (column-major) order and sparse outputs densified."""
    from hydroexo_sim.model.codegen import NumpyFunction
    from hydroexo_sim.model.exo_model import _Callers
    from hydroexo_sim.model.exo_model import compiled as model_functions

    fns = model_functions(ExoModel.default().params)
    rng = np.random.default_rng(5)
    for name in _Callers.NAMES:  # every function ExoModel calls
        f = getattr(fns, name)
        fast = NumpyFunction(f)
        for _ in range(5):
            args = [rng.uniform(-1, 1, (f.size1_in(i), f.size2_in(i))) for i in range(f.n_in())]
            ref = f(*args)
            ref = [ref] if f.n_out() == 1 else ref
            got = fast(*args)
            # columns also as 1-D arrays, as the per-sample callers pass them (assigned directly)
            got_1d = fast(*[a.ravel() if a.shape[1] == 1 else a for a in args])
            assert len(got) == len(got_1d) == f.n_out()
            for r, g, g1 in zip(ref, got, got_1d):
                r = np.asarray(ca.densify(r).full())
                np.testing.assert_array_equal(g, r.ravel() if r.shape[1] == 1 else r, err_msg=name)
                np.testing.assert_array_equal(g1, g, err_msg=name)
        out = fast(*args)[0]
        out += 1.0  # a returned array is the caller's own: the next call must not change it
        assert not np.shares_memory(out, fast(*args)[0])
        with pytest.raises(ValueError, match="expected"):
            fast(*args[:-1])

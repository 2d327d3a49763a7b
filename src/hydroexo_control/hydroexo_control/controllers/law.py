"""A per-sample law as one CasADi step function with declared state, inputs, parameters and outputs.

Every law of the cascade (intent (9)–(12), differentiator (13), C1 (47), C2/C3 (14)–(35)) is a
:class:`Law`: ``step(state, inputs, params) -> (next_state, outputs)``, each a dense column whose
entries are named by a :class:`Layout`. The controller objects evaluate the step compiled to C
(:class:`LawEvaluator`); the fused closed loop (:mod:`hydroexo_control.runs.fused`) calls the same
step symbolically inside one compiled period. The law is written once, in CasADi.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
import numpy.typing as npt

from hydroexo_sim.model.codegen import SX_OPTIONS, BufferedFunction, compiled

__all__ = ["Layout", "Law", "LawEvaluator", "LawRunner", "StateEntry", "compiled_packed", "saturate_expr",
           "projected_euler_step_expr"]


@dataclass(frozen=True)
class Layout:
    """Named entries of a packed vector, in order: ((name, size), ...)."""

    entries: tuple[tuple[str, int], ...]
    slices: dict[str, slice] = field(init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        out, i = {}, 0
        for name, n in self.entries:
            out[name] = slice(i, i + n)
            i += n
        object.__setattr__(self, "slices", out)

    @property
    def size(self) -> int:
        return sum(n for _, n in self.entries)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.entries)

    def split(self, v: Any) -> dict[str, Any]:
        """{name: the entries of ``v`` (a symbol or an array)}; a size-1 entry as a scalar."""
        return {name: (v[s.start] if s.stop - s.start == 1 else v[s]) for name, s in self.slices.items()}

    def pack(self, values: dict[str, npt.ArrayLike]) -> np.ndarray:
        """The packed vector of ``values`` (every name, each of its declared size)."""
        parts = []
        for name, n in self.entries:
            a = np.atleast_1d(np.asarray(values[name], dtype=float)).ravel()
            if a.size != n:
                raise ValueError(f"{name}: expected {n} numbers, got {a.size}")
            parts.append(a)
        return np.concatenate(parts) if parts else np.zeros(0)

    def symbols(self, name: str) -> tuple[ca.SX, dict[str, Any]]:
        """A symbol of this size and its named parts."""
        v = ca.SX.sym(name, self.size)
        return v, self.split(v)


def _column(layout: Layout, parts: dict[str, Any]) -> ca.SX:
    missing = set(layout.names) - set(parts)
    if missing:
        raise ValueError(f"law outputs missing: {sorted(missing)}")
    return ca.vertcat(*[ca.reshape(ca.SX(parts[name]), n, 1) if n > 1 else ca.SX(parts[name])
                        for name, n in layout.entries])


@dataclass(frozen=True)
class Law:
    """``step(state, inputs, params) -> (next_state, outputs)``, SX, with its four layouts."""

    name: str
    state: Layout
    inputs: Layout
    params: Layout
    outputs: Layout
    step: ca.Function

    @classmethod
    def build(cls, name: str, state: Sequence[tuple[str, int]], inputs: Sequence[tuple[str, int]],
              params: Sequence[tuple[str, int]], outputs: Sequence[tuple[str, int]], body: Any) -> Law:
        """The law whose ``body(state_parts, input_parts, param_parts) -> (next_state_parts,
        output_parts)`` (dicts of expressions keyed by the layouts' names) is its one definition."""
        ls, li, lp, lo = Layout(tuple(state)), Layout(tuple(inputs)), Layout(tuple(params)), Layout(tuple(outputs))
        s, sp = ls.symbols("state")
        u, up = li.symbols("inputs")
        p, pp = lp.symbols("params")
        nxt, out = body(sp, up, pp)
        f = ca.Function(name, [s, u, p], [_column(ls, nxt), _column(lo, out)], ["state", "inputs", "params"],
                        ["next_state", "outputs"], SX_OPTIONS)
        return cls(name, ls, li, lp, lo, f)

    def packed(self) -> ca.Function:
        """The step with [state; inputs; params] in one vector and [next_state; outputs] in one."""
        x = ca.SX.sym("x", self.state.size + self.inputs.size + self.params.size)
        a, b = self.state.size, self.state.size + self.inputs.size
        nxt, out = self.step(x[0:a], x[a:b], x[b:])
        return ca.Function(f"{self.name}_packed", [x], [ca.vertcat(nxt, out)], SX_OPTIONS)


_PACKED: dict[int, tuple[Law, ca.Function]] = {}


def compiled_packed(law: Law, compile_to_c: bool = True) -> ca.Function:
    """:meth:`Law.packed` compiled to C (or the VM), once per law object in a process."""
    if not compile_to_c:
        return law.packed()
    if id(law) not in _PACKED:
        _PACKED[id(law)] = (law, compiled(law.packed()))
    return _PACKED[id(law)][1]


class LawEvaluator:
    """One law compiled to C (CasADi VM if no compiler) and evaluated in bound numpy buffers.

    ``state``, ``inputs``, ``params`` are views into the packed input; :meth:`step` evaluates,
    moves the next state into ``state`` and returns the outputs (a view, valid until the next call).
    Not thread-safe (one workspace).
    """

    def __init__(self, law: Law, compile_to_c: bool = True):
        self.law = law
        self._f = BufferedFunction(compiled_packed(law, compile_to_c))
        a, b = law.state.size, law.state.size + law.inputs.size
        self.state, self.inputs, self.params = self._f.x[0:a], self._f.x[a:b], self._f.x[b:]
        self._next, self.outputs = self._f.y[0:a], self._f.y[a:]
        self._eval = self._f._eval

    def step(self) -> np.ndarray:
        """Evaluate and move to the next state; the outputs (a view)."""
        self._eval()
        self.state[:] = self._next
        return self.outputs

    def evaluate(self) -> np.ndarray:
        """Evaluate without moving on (see :meth:`commit`); the outputs (a view)."""
        self._eval()
        return self.outputs

    def commit(self) -> None:
        """Move to the next state of the last :meth:`evaluate`."""
        self.state[:] = self._next

    def output(self, name: str) -> np.ndarray:
        """A copy of the named output of the last step."""
        return self.outputs[self.law.outputs.slices[name]].copy()


class StateEntry:
    """A named entry of a :class:`LawRunner`'s law state as an attribute: read, a copy; written,
    in place."""

    def __init__(self, doc: str) -> None:
        self.__doc__ = doc
        self.name = ""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, obj: LawRunner | None, owner: type | None = None) -> Any:
        if obj is None:
            return self
        return obj._ev.state[obj._ev.law.state.slices[self.name]].copy()

    def __set__(self, obj: LawRunner, value: npt.ArrayLike) -> None:
        obj._ev.state[obj._ev.law.state.slices[self.name]] = value


class LawRunner:
    """What the controller objects share: ``_ev`` evaluates their :class:`Law`; its packed state
    and parameters are what the fused loop starts from."""

    _ev: LawEvaluator

    @property
    def law(self) -> Law:
        return self._ev.law

    @property
    def state(self) -> np.ndarray:
        """The law's packed state (a view; layout ``self.law.state``)."""
        return self._ev.state

    @property
    def params(self) -> np.ndarray:
        """The law's packed parameters (a view; layout ``self.law.params``)."""
        return self._ev.params


def saturate_expr(u_raw: Any, u_max: Any) -> tuple[Any, Any]:
    """(u, saturated) of the valve command: clip(u_raw, ±u_max), and 0 V where u_raw is not finite
    (the cylinders lock); ``saturated`` is 1 where u differs from u_raw (NaN included)."""
    finite = ca.fabs(u_raw) < ca.inf
    clipped = ca.if_else(u_raw < -u_max, -u_max, ca.if_else(u_raw > u_max, u_max, u_raw))
    u = ca.if_else(finite, clipped, 0.0)
    return u, ca.if_else(finite, clipped != u_raw, 1.0)


def projected_euler_step_expr(theta: Any, rate: Any, dt: Any, lo: Any, hi: Any, adapted: Any = 1.0) -> Any:
    """θ(t + dt) = clip(θ + dt·rate, lo, hi) where ``adapted``, θ elsewhere: the sampled-data form of
    the projection Proj of (9) (see :func:`.projection.projected_euler_step`). Written with
    if_else, not fmin/fmax, so that a NaN propagates."""
    new = theta + dt * rate
    clipped = ca.if_else(new < lo, lo, ca.if_else(new > hi, hi, new))
    return ca.if_else(adapted, clipped, theta)

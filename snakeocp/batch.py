"""Evaluate a CasADi SX Function at many samples at once with numpy.

After a simulation the actuator torques and the outputs are needed at every
output sample (thousands of them). ``Function.map`` evaluates the graph once
per sample in CasADi's virtual machine; here the same instruction list is
translated once into straight-line numpy code in which every work variable is
a vector over the samples, so each instruction costs one numpy operation for
all samples. For the complex model's computed torque (about 6000 instructions)
on 4001 samples this is roughly ten times faster than ``map``.

Only elementwise operations are translated; a Function with anything else
(calls, linear solves, MX) falls back to ``Function.map``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["batch_function"]

_BINARY = {ca.OP_ADD: "{a} + {b}", ca.OP_SUB: "{a} - {b}", ca.OP_MUL: "{a} * {b}",
           ca.OP_DIV: "{a} / {b}", ca.OP_POW: "np.power({a}, {b})",
           ca.OP_CONSTPOW: "np.power({a}, {b})", ca.OP_ATAN2: "np.arctan2({a}, {b})",
           ca.OP_FMIN: "np.minimum({a}, {b})", ca.OP_FMAX: "np.maximum({a}, {b})",
           ca.OP_LT: "1.0 * ({a} < {b})", ca.OP_LE: "1.0 * ({a} <= {b})",
           ca.OP_EQ: "1.0 * ({a} == {b})", ca.OP_NE: "1.0 * ({a} != {b})",
           ca.OP_AND: "1.0 * np.logical_and({a}, {b})",
           ca.OP_OR: "1.0 * np.logical_or({a}, {b})",
           ca.OP_IF_ELSE_ZERO: "np.where({a} != 0, {b}, 0.0)",
           ca.OP_COPYSIGN: "np.copysign({a}, {b})", ca.OP_FMOD: "np.fmod({a}, {b})",
           ca.OP_HYPOT: "np.hypot({a}, {b})"}
_UNARY = {ca.OP_ASSIGN: "{a}", ca.OP_NEG: "-{a}", ca.OP_EXP: "np.exp({a})",
          ca.OP_LOG: "np.log({a})", ca.OP_SQRT: "np.sqrt({a})", ca.OP_SQ: "{a} * {a}",
          ca.OP_TWICE: "2.0 * {a}", ca.OP_SIN: "np.sin({a})", ca.OP_COS: "np.cos({a})",
          ca.OP_TAN: "np.tan({a})", ca.OP_ASIN: "np.arcsin({a})",
          ca.OP_ACOS: "np.arccos({a})", ca.OP_ATAN: "np.arctan({a})",
          ca.OP_FABS: "np.abs({a})", ca.OP_SIGN: "np.sign({a})",
          ca.OP_INV: "1.0 / {a}", ca.OP_SINH: "np.sinh({a})", ca.OP_COSH: "np.cosh({a})",
          ca.OP_TANH: "np.tanh({a})", ca.OP_FLOOR: "np.floor({a})",
          ca.OP_CEIL: "np.ceil({a})", ca.OP_NOT: "1.0 * np.logical_not({a})",
          ca.OP_ERF: "_erf({a})"}


def _translate(f: ca.Function) -> str | None:
    if not f.is_a("SXFunction"):
        return None
    lines = ["def _batch(inputs, k):"]
    for j in range(f.n_out()):
        lines.append(f"    o{j} = np.zeros(({f.nnz_out(j)}, k))")
    for i in range(f.n_instructions()):
        op = f.instruction_id(i)
        if op == ca.OP_INPUT:
            src, nz = f.instruction_input(i)
            lines.append(f"    w{f.instruction_output(i)[0]} = inputs[{src}][{nz}]")
        elif op == ca.OP_OUTPUT:
            dst, nz = f.instruction_output(i)
            lines.append(f"    o{dst}[{nz}] = w{f.instruction_input(i)[0]}")
        elif op == ca.OP_CONST:
            lines.append(f"    w{f.instruction_output(i)[0]} = {f.instruction_constant(i)!r}")
        elif op in _BINARY:
            a, b = f.instruction_input(i)
            expr = _BINARY[op].format(a=f"w{a}", b=f"w{b}")
            lines.append(f"    w{f.instruction_output(i)[0]} = {expr}")
        elif op in _UNARY:
            a = f.instruction_input(i)[0]
            lines.append(f"    w{f.instruction_output(i)[0]} = {_UNARY[op].format(a=f'w{a}')}")
        else:
            return None
    lines.append("    return [" + ", ".join(f"o{j}" for j in range(f.n_out())) + "]")
    return "\n".join(lines)


def _erf(x):
    from scipy.special import erf
    return erf(x)


class _Batched:
    def __init__(self, f, known_as: str | None = None, name: str | None = None):
        from . import compiled

        self._fn = None
        self._maps: dict = {}
        if compiled.enabled():
            g = compiled.compile_function(f, with_jacobian=False, known_as=known_as,
                                          name=name)
            self._use(g)
            if g.is_a("External"):          # compiled C, mapped over the samples
                return
        else:
            self._use(f if isinstance(f, ca.Function) else f())
        source = _translate(self.f)
        if source is not None:
            namespace = {"np": np, "_erf": _erf}
            exec(compile(source, f"<batch {self.f.name()}>", "exec"), namespace)
            self._fn = namespace["_batch"]

    def _use(self, f: ca.Function) -> None:
        self.f = f
        self._sizes = [f.nnz_in(i) for i in range(f.n_in())]

    @property
    def vectorised(self) -> bool:
        return self._fn is not None

    def __call__(self, *args, k: int) -> list[np.ndarray]:
        """Inputs as (nnz_i, k) arrays (or (nnz_i,) to broadcast); outputs (nnz_j, k)."""
        inputs = []
        for size, a in zip(self._sizes, args):
            a = np.asarray(a, dtype=float)
            if a.ndim == 1:
                a = np.broadcast_to(a[:, None], (size, k))
            if a.shape != (size, k):
                raise ValueError(f"{self.f.name()}: input of shape {a.shape}, expected "
                                 f"({size}, {k})")
            inputs.append(a)
        if self._fn is not None:
            outs = self._fn(inputs, k)
            return [np.broadcast_to(o, (o.shape[0], k)).copy() for o in outs]
        if all(self.f.sparsity_out(j).is_dense() for j in range(self.f.n_out())):
            return self._evaluate_chunks(inputs, k)
        res = self._mapped(k)(*inputs)
        res = res if isinstance(res, (list, tuple)) else [res]
        return [np.array(r).reshape(-1, k) for r in res]

    def _mapped(self, k: int) -> ca.Function:
        mapped = self._maps.get(k)
        if mapped is None:                   # building a map costs 1.6 us per sample
            mapped = self._maps[k] = self.f.map(k)
        return mapped

    def _evaluate_chunks(self, inputs: list, k: int) -> list[np.ndarray]:
        """``f`` (dense outputs) mapped over chunks of CHUNK samples and evaluated on
        numpy memory through the map's buffer: the same numbers as one map of ``k``
        called with DM arguments, without converting (n, 4001) matrices to DM and
        back (3-10x the evaluation itself) or building a map of ``k`` (building a map
        costs about 1 us per sample and Function in every process). The last chunk
        is padded with copies of the last sample, so one map of CHUNK serves every
        chunk (each sample is evaluated on its own: the padding changes nothing).

        Args:
            inputs: ``(nnz_i, k)`` arrays.
            k: the number of samples.
        """
        rows = [np.ascontiguousarray(a.T) for a in inputs]      # one sample per row
        outs = [np.empty((k, self.f.nnz_out(j))) for j in range(self.f.n_out())]
        size = min(CHUNK, k)
        buf, evaluate = self._mapped(size).buffer()
        for start in range(0, k, size):
            stop = min(start + size, k)
            if stop - start < size:            # the last chunk, padded
                pad = size - (stop - start)
                args = [np.concatenate([a[start:stop], np.repeat(a[-1:], pad, axis=0)])
                        for a in rows]
                res = [np.empty((size, o.shape[1])) for o in outs]
            else:
                args = [a[start:stop] for a in rows]
                res = [o[start:stop] for o in outs]
            for i, a in enumerate(args):
                buf.set_arg(i, memoryview(a))
            for j, o in enumerate(res):
                buf.set_res(j, memoryview(o))
            evaluate()
            if stop - start < size:
                for o, r in zip(outs, res):
                    o[start:stop] = r[:stop - start]
        return [np.ascontiguousarray(o.T) for o in outs]


#: samples per mapped call of :meth:`_Batched._evaluate_chunks`
CHUNK = 128


def batch_function(f, known_as: str | None = None, name: str | None = None) -> _Batched:
    """A callable evaluating ``f`` at ``k`` samples: ``g(*inputs, k=k)``.

    Args:
        f: the CasADi Function (SX-based), evaluated column by column; or, with
            ``known_as`` and ``name``, a callable of no arguments that returns it,
            called only when its compiled library is not found by ``known_as``.
        known_as: a string that determines ``f``, under which its compiled library's
            key is remembered (see :func:`snakeocp.compiled.compile_function`).
        name: ``f``'s name (taken only when ``f`` is a callable).
    """
    return _Batched(f, known_as, name)

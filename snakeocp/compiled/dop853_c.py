"""The C of the DOP853 integrator of :mod:`snakeocp.compiled.native`: the step's
stages and error estimate written from :mod:`snakeocp.compiled.dop853_tableau`, and
the driver that steps onto the output times calling an ODE's generated C (see
``native``'s docstring for the method). Text only: nothing here compiles or loads.
"""

from __future__ import annotations

import casadi as ca

from . import dop853_tableau as tab

__all__ = ["BETA", "DRIVER", "library_source", "stages_source"]

#: Hairer's PI stabilisation of the step control (0: the plain controller; 0.04 took
#: 10-15 % more evaluations on Fig. 5 of both models, though fewer rejections)
BETA = 0.0


def _combination(target: str, base: str, row: dict, scale: str = "h") -> str:
    """C for ``target[i] = base[i] + scale * sum_j row[j] * K[j][i]`` over i."""
    terms = " + ".join(f"({v!r}) * K[{j}][i]" for j, v in row.items())
    return (f"    for (i = 0; i < NX; ++i) {target}[i] = {base}[i] + {scale} * ({terms});\n")


def stages_source() -> str:
    """C of the step (stages 1-11 and the new state) and of the error estimate."""
    step = ["static int step_stages(rk_ctx* c, double t, double h, const double* x,\n"
            "                       double** K, double* y, double* xnew) {\n    int i;\n"]
    for s in range(1, tab.N_STAGES):
        step.append(_combination("y", "x", tab.A[s]))
        step.append(f"    if (rhs(c, t + ({tab.C[s]!r}) * h, y, K[{s}])) return 1;\n")
    step.append(_combination("xnew", "x", tab.A[tab.N_STAGES]))
    step.append("    return 0;\n}\n\n")
    err = ["static double error_norm(double h, double** K, const double* x,\n"
           "                         const double* xnew, double rtol, double atol) {\n"
           "    double e5 = 0.0, e3 = 0.0, d5, d3, sc, deno; int i;\n"
           "    for (i = 0; i < NX; ++i) {\n"
           "        sc = atol + rtol * fmax(fabs(x[i]), fabs(xnew[i]));\n"]
    for name, row in (("d5", tab.E5), ("d3", tab.E3)):
        terms = " + ".join(f"({v!r}) * K[{j}][i]" for j, v in row.items())
        err.append(f"        {name} = ({terms}) / sc;\n")
    err.append("        e5 += d5 * d5; e3 += d3 * d3;\n    }\n"
               "    if (e5 == 0.0 && e3 == 0.0) return 0.0;\n"
               "    deno = e5 + 0.01 * e3;\n"
               "    return fabs(h) * e5 / sqrt(deno * NX);\n}\n\n")
    return "".join(step + err)


DRIVER = r"""
/* snakeocp.compiled.native: DOP853 stepping onto the output times, calling the
   ODE above */
#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define NX @NX@
#define BETA @BETA@
enum { DONE = 0, BUDGET = 1, TOO_MUCH_WORK = 2, STEP_TOO_SMALL = 3, NOT_FINITE = 4,
       NO_MEMORY = 5 };

typedef struct { const double* p; casadi_int* iw; double* w; long long nfev; } rk_ctx;

static int rhs(rk_ctx* c, double t, const double* x, double* out) {
    const double* arg[@SZ_ARG@]; double* res[@SZ_RES@]; int i;
    arg[0] = &t; arg[1] = x; arg[2] = c->p; res[0] = out;
    c->nfev++;
    if (@FNAME@(arg, res, c->iw, c->w, 0)) return 1;
    for (i = 0; i < NX; ++i) if (!isfinite(out[i])) return 1;
    return 0;
}

@STAGES@
static double scaled_norm(const double* v, const double* x, double rtol, double atol) {
    double s = 0.0, q; int i;
    for (i = 0; i < NX; ++i) { q = v[i] / (atol + rtol * fabs(x[i])); s += q * q; }
    return sqrt(s / NX);
}

/* Hairer's starting step from f(t, x) and one explicit Euler step */
static double first_step(rk_ctx* c, double t, double hmax, const double* x, double** K,
                         double* y, double rtol, double atol) {
    double d0 = scaled_norm(x, x, rtol, atol), d1 = scaled_norm(K[0], x, rtol, atol);
    double h = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1, d2, h1; int i;
    h = fmin(h, hmax);
    for (i = 0; i < NX; ++i) y[i] = x[i] + h * K[0][i];
    if (rhs(c, t + h, y, K[1])) return 1e-6 * hmax;
    for (i = 0; i < NX; ++i) K[1][i] -= K[0][i];
    d2 = scaled_norm(K[1], x, rtol, atol) / h;
    h1 = fmax(d1, d2) <= 1e-15 ? fmax(1e-6, h * 1e-3) : pow(0.01 / fmax(d1, d2), 1.0 / 8.0);
    return fmin(fmin(100.0 * h, h1), hmax);
}

/* Integrate from *t_io, x_io to grid[n_out - 1], writing the state at each grid
   time into xout (row by row); *h_io: step to try (0: estimate it), the next step
   on return. counters += [steps, accepted, rejected, evaluations]; counters[4]: steps
   since the last output time (in and out, so that a resumed call goes on counting
   towards max_steps). Returns DONE,
   BUDGET (max_fev evaluations used: call again from *t_io with the grid times not
   reached) or a failure code; *reached: grid times written. */
int snake_dop853(double* t_io, double* x_io, double* h_io, const double* p, int n_out,
                 const double* grid, double* xout, double rtol, double atol,
                 long long max_steps, long long max_fev, long long* counters, int* reached) {
    double *mem = malloc(sizeof(double) * (NX * 16 + @SZ_W@ + 1));
    casadi_int *iw = malloc(sizeof(casadi_int) * (@SZ_IW@ + 1));
    double *K[13], *x, *y, *xnew, *tmp, t = *t_io, h = *h_io, err, fac, gap;
    double err_old = 1e-4;
    long long since_output = counters[4]; int k = 0, status = DONE, i, hit, rejected = 0;
    int bad = 0;
    rk_ctx c;
    if (!mem || !iw) { free(mem); free(iw); *reached = 0; return NO_MEMORY; }
    for (i = 0; i < 13; ++i) K[i] = mem + i * NX;
    x = mem + 13 * NX; y = mem + 14 * NX; xnew = mem + 15 * NX;
    c.p = p; c.iw = iw; c.w = mem + 16 * NX; c.nfev = 0;
    memcpy(x, x_io, sizeof(double) * NX);
    if (rhs(&c, t, x, K[0])) status = NOT_FINITE;
    else if (!(h > 0.0)) h = first_step(&c, t, grid[n_out - 1] - t, x, K, y, rtol, atol);
    while (status == DONE && k < n_out) {
        if (grid[k] <= t) {            /* an output time repeated: the state again */
            memcpy(xout + (size_t)k * NX, x, sizeof(double) * NX);
            k++; continue;
        }
        if (c.nfev >= max_fev) { status = BUDGET; break; }
        if (since_output >= max_steps) { status = TOO_MUCH_WORK; break; }
        if (h < 16.0 * DBL_EPSILON * fmax(fabs(t), 1.0)) {
            status = bad ? NOT_FINITE : STEP_TOO_SMALL; break;
        }
        /* every output time is a step end: the last step before it is shortened
           (or the last two share the gap), so no sample is interpolated */
        gap = grid[k] - t;
        hit = 1.01 * h >= gap;
        if (hit) h = gap;
        else if (2.0 * h > gap) h = 0.5 * gap;
        since_output++; counters[0]++;
        /* a NaN or inf anywhere (a stage, the estimate, f at the new state) is bad */
        bad = step_stages(&c, t, h, x, K, y, xnew);
        err = bad ? NAN : error_norm(h, K, x, xnew, rtol, atol);
        if (!bad && err <= 1.0) bad = rhs(&c, hit ? grid[k] : t + h, xnew, K[12]);
        else if (!bad && !(err <= HUGE_VAL)) bad = 1;
        if (bad || err > 1.0) {
            fac = bad ? 0.1 : fmax(1.0 / 3.0, 0.9 * pow(err, -1.0 / 8.0));
            h *= fac; rejected = 1; counters[2]++;
            continue;
        }
        counters[1]++;
        /* PI control (Hairer's beta; 0: the plain controller) */
        fac = 0.9 * pow(fmax(err, 1e-10), BETA * 0.2 - 0.125) * pow(err_old, BETA);
        fac = fmin(6.0, fmax(1.0 / 3.0, fac));
        if (rejected) fac = fmin(fac, 1.0);
        err_old = fmax(err, 1e-4);
        rejected = 0;
        t = hit ? grid[k] : t + h;
        h *= fac;
        tmp = x; x = xnew; xnew = tmp;
        tmp = K[0]; K[0] = K[12]; K[12] = tmp;
        if (hit) {
            memcpy(xout + (size_t)k * NX, x, sizeof(double) * NX);
            k++; since_output = 0;
        }
    }
    *t_io = t; *h_io = h; *reached = k;
    memcpy(x_io, x, sizeof(double) * NX);
    counters[3] += c.nfev; counters[4] = since_output;
    free(mem); free(iw);
    return status;
}
"""


def library_source(f: ca.Function) -> str:
    """The C of ``f`` (CasADi's code generator) followed by the DOP853 driver that calls
    it (:data:`DRIVER` with ``f``'s sizes and name, :data:`BETA` and the stages).

    Args:
        f: a Function of ``(t, x, p)`` returning ``xdot``.
    """
    cg = ca.CodeGenerator(f"{f.name()}.c", {"with_header": False})
    cg.add(f)
    driver = (DRIVER.replace("@NX@", str(f.nnz_in(1))).replace("@FNAME@", f.name())
              .replace("@BETA@", repr(BETA))
              .replace("@SZ_ARG@", str(max(f.sz_arg(), 3)))
              .replace("@SZ_RES@", str(max(f.sz_res(), 1)))
              .replace("@SZ_W@", str(f.sz_w())).replace("@SZ_IW@", str(f.sz_iw()))
              .replace("@STAGES@", stages_source()))
    return cg.dump() + driver

"""OSQP's solution polishing, reimplemented in C99 with static memory for the generated solver.

OSQP's embedded modes leave polishing out (it allocates), but the Python OSQP backend polishes
(:class:`~throttlectl.strategies.mpc.osqp_backend.OSQPOptions`): the ADMM answer, good to the
tolerance only (~1e-3 N m on the tip-in steps), becomes the exact solution of the guessed active
set. So the C polishes as OSQP 1.1.3's ``src/polish.c`` does, in OSQP's scaled coordinates:

1. guess the active set from the ADMM iterates: row ``j`` lower-active if ``z_j - l_j < -y_j`` or
   ``l_j = u_j``, else upper-active if ``u_j - z_j < y_j``;
2. none active: nothing to do (OSQP: "polishing not needed");
3. solve the regularised reduced KKT system
   ``[P + delta I, A_r'; A_r, -delta I] [x; y_r] = [-q; b_r]`` (``b_r`` the active bounds), then
   ``polish_refine_iter`` steps of iterative refinement against the unregularised matrix;
4. ``z = A x``, ``y`` from ``y_r`` (zero off the active set), then ``y <- y + z``,
   ``z <- proj_[l,u](y)``, ``y <- y - z``;
5. accept if the unscaled residuals fall (OSQP's three-way test), then the iterates ``x, z, y``
   become the polished ones (they warm start the next solve) and the solution is stored again.

The reduced system is factorised densely (LDL', no pivoting: the matrix is quasi-definite) in
static arrays sized for every constraint active; OSQP uses QDLDL on the sparse one, so the two
differ by rounding only, which the refinement removes.
"""

from __future__ import annotations


def polish_c(prefix: str, n: int, m: int, delta: float, refine_iter: int) -> str:
    """The static C function ``polish(void)`` for ``prefix``'s generated solver (``n``
    variables, ``m`` constraints)."""
    from throttlectl.strategies.embedded.cwriter import c_number

    k = n + m
    S = f"{prefix}_solver"
    return f"""\
/* ---- OSQP's polishing (src/polish.c of OSQP 1.1.3) with static memory ---- */
#define POL_N {n}
#define POL_M {m}
#define POL_K {k}
static OSQPFloat pol_P[POL_N * POL_N]; /* dense P (OSQP-scaled, both triangles) */
static OSQPFloat pol_A[POL_M * POL_N]; /* dense A (OSQP-scaled) */
static int pol_ready = 0;
static OSQPFloat pol_L[POL_K * (POL_K + 1) / 2]; /* LDL' factor, packed lower by rows */
static OSQPFloat pol_D[POL_K];
static int pol_rows[POL_M];
static signed char pol_flag[POL_M];
static OSQPFloat pol_b[POL_K], pol_sol[POL_K], pol_r[POL_K];
static OSQPFloat pol_x[POL_N], pol_z[POL_M], pol_y[POL_M];

#define POL_LIDX(i, j) ((i) * ((i) + 1) / 2 + (j))

static void pol_densify(void)
{{
    const OSQPCscMatrix *P = {S}.work->data->P->csc, *A = {S}.work->data->A->csc;
    OSQPInt c, t;
    int i;
    for (i = 0; i < POL_N * POL_N; ++i) pol_P[i] = 0;
    for (i = 0; i < POL_M * POL_N; ++i) pol_A[i] = 0;
    for (c = 0; c < P->n; ++c)
        for (t = P->p[c]; t < P->p[c + 1]; ++t) {{  /* upper triangle stored */
            pol_P[P->i[t] * POL_N + c] = P->x[t];
            pol_P[c * POL_N + P->i[t]] = P->x[t];
        }}
    for (c = 0; c < A->n; ++c)
        for (t = A->p[c]; t < A->p[c + 1]; ++t) pol_A[A->i[t] * POL_N + c] = A->x[t];
    pol_ready = 1;
}}

/* K(i, j), i >= j, of the regularised reduced KKT matrix with na active rows. */
static OSQPFloat pol_kkt(int i, int j)
{{
    const OSQPFloat delta = (OSQPFloat){c_number(delta)};
    if (i < POL_N) return pol_P[i * POL_N + j] + (i == j ? delta : 0);
    if (j < POL_N) return pol_A[pol_rows[i - POL_N] * POL_N + j];
    return i == j ? -delta : 0;
}}

static void pol_factor(int dim)
{{
    int i, j, t;
    for (j = 0; j < dim; ++j) {{
        OSQPFloat d = pol_kkt(j, j);
        for (t = 0; t < j; ++t) d -= pol_L[POL_LIDX(j, t)] * pol_L[POL_LIDX(j, t)] * pol_D[t];
        pol_D[j] = d;
        pol_L[POL_LIDX(j, j)] = 1;
        for (i = j + 1; i < dim; ++i) {{
            OSQPFloat v = pol_kkt(i, j);
            for (t = 0; t < j; ++t) v -= pol_L[POL_LIDX(i, t)] * pol_L[POL_LIDX(j, t)] * pol_D[t];
            pol_L[POL_LIDX(i, j)] = v / d;
        }}
    }}
}}

/* v <- K^-1 v with the factor of pol_factor */
static void pol_solve(OSQPFloat *v, int dim)
{{
    int i, t;
    for (i = 0; i < dim; ++i)
        for (t = 0; t < i; ++t) v[i] -= pol_L[POL_LIDX(i, t)] * v[t];
    for (i = 0; i < dim; ++i) v[i] /= pol_D[i];
    for (i = dim - 1; i >= 0; --i)
        for (t = i + 1; t < dim; ++t) v[i] -= pol_L[POL_LIDX(t, i)] * v[t];
}}

/* 1: polished solution accepted, 0: rejected, -1: no active set (OSQP's status_polish) */
static int polish(void)
{{
    OSQPWorkspace *w = {S}.work;
    OSQPInfo *info = {S}.info;
    const OSQPFloat *z = w->z->values, *y = w->y->values;
    const OSQPFloat *l = w->data->l->values, *u = w->data->u->values, *q = w->data->q->values;
    const OSQPFloat *Dinv = w->scaling->Dinv->values, *Einv = w->scaling->Einv->values;
    OSQPFloat prim = 0, dual = 0;
    int na = 0, dim, i, j, a, it;
    if (!pol_ready) pol_densify();
    for (j = 0; j < POL_M; ++j) {{
        if ((z[j] - l[j] < -y[j]) || (l[j] == u[j])) pol_flag[j] = -1;
        else if (u[j] - z[j] < y[j]) pol_flag[j] = 1;
        else pol_flag[j] = 0;
        if (pol_flag[j]) pol_rows[na++] = j;
    }}
    if (na == 0) return -1; /* no active set: OSQP keeps the ADMM solution */
    dim = POL_N + na;
    pol_factor(dim);
    for (i = 0; i < POL_N; ++i) pol_b[i] = -q[i];
    for (a = 0; a < na; ++a) pol_b[POL_N + a] = pol_flag[pol_rows[a]] < 0 ? l[pol_rows[a]]
                                                                        : u[pol_rows[a]];
    for (i = 0; i < dim; ++i) pol_sol[i] = pol_b[i];
    pol_solve(pol_sol, dim);
    for (it = 0; it < {int(refine_iter)}; ++it) {{ /* iterative refinement on [P A_r'; A_r 0] */
        for (i = 0; i < POL_N; ++i) {{
            OSQPFloat acc = pol_b[i];
            for (j = 0; j < POL_N; ++j) acc -= pol_P[i * POL_N + j] * pol_sol[j];
            for (a = 0; a < na; ++a) acc -= pol_A[pol_rows[a] * POL_N + i] * pol_sol[POL_N + a];
            pol_r[i] = acc;
        }}
        for (a = 0; a < na; ++a) {{
            OSQPFloat acc = pol_b[POL_N + a];
            for (j = 0; j < POL_N; ++j) acc -= pol_A[pol_rows[a] * POL_N + j] * pol_sol[j];
            pol_r[POL_N + a] = acc;
        }}
        pol_solve(pol_r, dim);
        for (i = 0; i < dim; ++i) pol_sol[i] += pol_r[i];
    }}
    for (i = 0; i < POL_N; ++i) pol_x[i] = pol_sol[i];
    for (j = 0, a = 0; j < POL_M; ++j) {{
        OSQPFloat acc = 0;
        for (i = 0; i < POL_N; ++i) acc += pol_A[j * POL_N + i] * pol_x[i];
        pol_z[j] = acc;
        pol_y[j] = pol_flag[j] ? pol_sol[POL_N + a++] : 0;
    }}
    for (j = 0; j < POL_M; ++j) {{ /* z in C, y in the normal cone of C at z */
        OSQPFloat v = pol_y[j] + pol_z[j];
        pol_z[j] = v < l[j] ? l[j] : (v > u[j] ? u[j] : v);
        pol_y[j] = v - pol_z[j];
    }}
    for (j = 0; j < POL_M; ++j) {{ /* unscaled primal residual ||E^-1 (A x - z)|| */
        OSQPFloat acc = 0, r;
        for (i = 0; i < POL_N; ++i) acc += pol_A[j * POL_N + i] * pol_x[i];
        r = Einv[j] * (acc - pol_z[j]);
        if (r < 0) r = -r;
        if (r > prim) prim = r;
    }}
    for (i = 0; i < POL_N; ++i) {{ /* unscaled dual residual c^-1 ||D^-1 (q + P x + A' y)|| */
        OSQPFloat acc = q[i], r;
        for (j = 0; j < POL_N; ++j) acc += pol_P[i * POL_N + j] * pol_x[j];
        for (j = 0; j < POL_M; ++j) acc += pol_A[j * POL_N + i] * pol_y[j];
        r = Dinv[i] * acc;
        if (r < 0) r = -r;
        if (r > dual) dual = r;
    }}
    dual *= w->scaling->cinv;
    if ((prim < info->prim_res && dual < info->dual_res) ||
        (prim < info->prim_res && info->dual_res < 1e-10) ||
        (dual < info->dual_res && info->prim_res < 1e-10)) {{
        info->prim_res = prim;
        info->dual_res = dual;
        for (i = 0; i < POL_N; ++i) w->x->values[i] = pol_x[i];
        for (j = 0; j < POL_M; ++j) {{
            w->z->values[j] = pol_z[j];
            w->y->values[j] = pol_y[j];
        }}
        store_solution(&{S}, {S}.solution);
        return 1;
    }}
    return 0;
}}
"""


__all__ = ["polish_c"]

/* mpc.c - MPC-COMP controller step (Barreto S. et al. 2014, eqs. 16-23). */
#include "omnimpc/mpc.h"

#include <math.h>
#include <string.h>

struct omc_controller {
    omc_config cfg;
    int nz, nb, nf, np;
    const omc_real *F, *Mss, *Hr, *Gr, *Pz, *Pp; /* setup data (copied in, or the caller's
                                                 * with data_in_place) */
    const omc_real *S, *Ad, *Bd, *L;       /* robust sign map, observer model and gain (same) */
    omc_real *store;                       /* where copied data go (NULL: in place) */
    omc_real *p, *gr, *lb, *ub, *zb, *y;   /* per-step work */
    omc_real *p_last, *zb_last;            /* last solved step, for the fallback plan (p, zb
                                            * and these swap places after a solved step) */
    omc_real *plan;                        /* u(k..k+hu-1) of the last solved step */
    omc_real *s_prev;                      /* OMC_SIGN_ROBUST: last sign (hysteresis) */
    omc_real *xhat, *dhat;                 /* observer: predicted x(k), d(k) */
    omc_real *d_last;                      /* d_hat of the last solved step (its plan) */
    omc_real *s_prev0, *xhat0, *dhat0;     /* the same before the last step (omc_step_again) */
    int have_S;                            /* S given (else z = x) */
    int obs_init;                          /* the observer has a prediction */
    int obs_init0;                         /* obs_init before the last step */
    int have_plan;                         /* a solved step exists */
    int plan_fresh;                        /* plan[] matches p_last / zb_last */
    int plan_pos;                          /* index into plan of the last applied move */
    omq_solver *qp;
    int ready;
};

static size_t align8(size_t n) { return (n + 7u) & ~(size_t)7u; }

void omc_default_config(omc_config *c)
{
    if (!c) return;
    c->hp = OMC_DEFAULT_HP;
    c->hu = OMC_DEFAULT_HU;
    c->bound_all = 0;
    c->compensate = 1;
    c->sign_mode = OMC_SIGN_ZERO;
    c->ubar_mode = OMC_UBAR_ZERO;
    c->sign_threshold[0] = OMC_DEFAULT_SIGN_THRESHOLD_V;
    c->sign_threshold[1] = OMC_DEFAULT_SIGN_THRESHOLD_VN;
    c->sign_threshold[2] = OMC_DEFAULT_SIGN_THRESHOLD_W;
    c->u_max = OMC_DEFAULT_U_MAX;
    c->data_in_place = 0;
    omq_default_settings(&c->qp);
    c->sign_on[0] = c->sign_on[1] = c->sign_on[2] = OMC_R(0.0);
    c->sign_off[0] = c->sign_off[1] = c->sign_off[2] = OMC_R(0.0);
    c->sign_ref[0] = c->sign_ref[1] = c->sign_ref[2] = OMC_R(0.0);
    c->observer = 0;
    c->d_max = OMC_R(6.0);
}

static int dims(const omc_config *c, int *nz, int *nb, int *np)
{
    if (!c || c->hu < 1 || c->hu > OMC_HU_MAX || c->hp < c->hu || c->hp > OMC_HP_MAX) return 0;
    *nz = 3 * c->hu;
    *nb = c->bound_all ? *nz : 3;
    *np = 6 + 3 * c->hp + 3 * c->hu;
    return 1;
}

size_t omc_calculate_size(const omc_config *c)
{
    int nz, nb, np;
    size_t doubles;
    if (!dims(c, &nz, &nb, &np)) return 0;
    {
        int nf = nz - nb;
        doubles = (c->data_in_place ? 0u : (size_t)(9 + 9 + nb * nb + nb * np + nf * nb +
                                                    nf * np + 9 + 9 + 9 + 18)) /* data, S Ad Bd L */
                  + (size_t)(np + 5 * nb) + (size_t)(np + nb) + (size_t)nz
                  + (size_t)(3 + 3 + 3 + 3 + 9); /* state: s_prev xhat dhat d_last, and the
                                                  * first three before the last step */
    }
    /* the solver's block starts 8-aligned (an odd count of floats with OMC_FLOAT) */
    return align8(sizeof(struct omc_controller)) + align8(doubles * sizeof(omc_real)) +
           omq_calculate_size(nb);
}

int omc_assign(const omc_config *c, void *memory, size_t size, omc_controller **out)
{
    int nz, nb, np, nf, err;
    omc_controller *m;
    omc_real *d;
    unsigned char *qp_mem;
    size_t need;
    if (!c || !out) return OMC_ERR_NULL;
    if (!dims(c, &nz, &nb, &np)) return OMC_ERR_DIMENSION;
    need = omc_calculate_size(c);
    if (!memory || size < need || ((size_t)memory & 7u)) return OMC_ERR_MEMORY;
    if (!(c->u_max > OMC_R(0.0)) || !isfinite(c->u_max) || c->sign_mode < 0 || c->sign_mode > 2 ||
        c->ubar_mode < 0 || c->ubar_mode > 2 || c->data_in_place < 0 || c->data_in_place > 1 ||
        c->observer < 0 || c->observer > 1 ||
        (c->observer && (!(c->d_max >= OMC_R(0.0)) || !isfinite(c->d_max))))
        return OMC_ERR_DATA;
    {
        int i;
        for (i = 0; i < 3; ++i)
            if (!(c->sign_threshold[i] >= OMC_R(0.0)) || !isfinite(c->sign_threshold[i]))
                return OMC_ERR_DATA;
        if (c->sign_mode == OMC_SIGN_ROBUST)
            for (i = 0; i < 3; ++i)
                if (!(c->sign_off[i] >= OMC_R(0.0)) || !(c->sign_on[i] >= c->sign_off[i]) ||
                    !isfinite(c->sign_on[i]) || !(c->sign_ref[i] >= OMC_R(0.0)) ||
                    !isfinite(c->sign_ref[i]))
                    return OMC_ERR_DATA;
    }
    nf = nz - nb;
    memset(memory, 0, need);
    m = (omc_controller *)memory;
    m->cfg = *c;
    m->nz = nz;
    m->nb = nb;
    m->nf = nf;
    m->np = np;
    d = (omc_real *)((unsigned char *)memory + align8(sizeof(struct omc_controller)));
    if (!c->data_in_place) {
        m->store = d;
        d += 9 + 9 + nb * nb + nb * np + nf * nb + nf * np + 9 + 9 + 9 + 18; /* + S Ad Bd L */
    }
    m->p = d; d += np;
    m->gr = d; d += nb;
    m->lb = d; d += nb;
    m->ub = d; d += nb;
    m->zb = d; d += nb;
    m->y = d; d += nb;
    m->p_last = d; d += np;
    m->zb_last = d; d += nb;
    m->plan = d; d += nz;
    m->s_prev = d; d += 3;
    m->xhat = d; d += 3;
    m->dhat = d; d += 3;
    m->d_last = d; d += 3;
    m->s_prev0 = d; d += 3;
    m->xhat0 = d; d += 3;
    m->dhat0 = d;
    qp_mem = (unsigned char *)memory + (need - omq_calculate_size(nb));
    err = omq_assign(nb, qp_mem, omq_calculate_size(nb), &m->qp);
    if (err != OMQ_OK) return OMC_ERR_MEMORY;
    *out = m;
    return OMC_OK;
}

static int all_finite(const omc_real *a, int n)
{
    int i;
    for (i = 0; i < n; ++i)
        if (!isfinite(a[i])) return 0;
    return 1;
}

int omc_setup(omc_controller *m, const omc_data *data)
{
    int nb, nf, np;
    if (!m || !data || !data->F || !data->Mss || !data->Hr || !data->Gr) return OMC_ERR_NULL;
    nb = m->nb;
    nf = m->nf;
    np = m->np;
    if (nf > 0 && (!data->Pz || !data->Pp)) return OMC_ERR_NULL;
    if (!all_finite(data->F, 9) || !all_finite(data->Mss, 9) || !all_finite(data->Hr, nb * nb) ||
        !all_finite(data->Gr, nb * np) || (nf > 0 && (!all_finite(data->Pz, nf * nb) ||
                                                      !all_finite(data->Pp, nf * np))))
        return OMC_ERR_DATA;
    if (m->store) {
        omc_real *d = m->store;
        memcpy(d, data->F, 9 * sizeof(omc_real));
        m->F = d; d += 9;
        memcpy(d, data->Mss, 9 * sizeof(omc_real));
        m->Mss = d; d += 9;
        memcpy(d, data->Hr, (size_t)(nb * nb) * sizeof(omc_real));
        m->Hr = d; d += nb * nb;
        memcpy(d, data->Gr, (size_t)(nb * np) * sizeof(omc_real));
        m->Gr = d; d += nb * np;
        m->Pz = d;
        m->Pp = d + nf * nb;
        if (nf > 0) {
            memcpy(d, data->Pz, (size_t)(nf * nb) * sizeof(omc_real));
            memcpy(d + nf * nb, data->Pp, (size_t)(nf * np) * sizeof(omc_real));
        }
    } else { /* data_in_place: the caller's arrays (e.g. const data in flash) */
        m->F = data->F;
        m->Mss = data->Mss;
        m->Hr = data->Hr;
        m->Gr = data->Gr;
        m->Pz = data->Pz;
        m->Pp = data->Pp;
    }
    /* the robust sign map and the observer: after F..Pp in the store (9 + 9 + 9 + 18) */
    m->have_S = 0;
    m->S = m->Ad = m->Bd = m->L = NULL;
    if (m->cfg.sign_mode == OMC_SIGN_ROBUST && data->S) {
        if (!all_finite(data->S, 9)) return OMC_ERR_DATA;
        m->have_S = 1;
    }
    if (m->cfg.observer) {
        if (!data->Ad || !data->Bd || !data->L) return OMC_ERR_NULL;
        if (!all_finite(data->Ad, 9) || !all_finite(data->Bd, 9) || !all_finite(data->L, 18))
            return OMC_ERR_DATA;
    }
    if (m->store) {
        omc_real *d = m->store + 9 + 9 + nb * nb + nb * np + nf * nb + nf * np;
        if (m->have_S) {
            memcpy(d, data->S, 9 * sizeof(omc_real));
            m->S = d;
        }
        d += 9;
        if (m->cfg.observer) {
            memcpy(d, data->Ad, 9 * sizeof(omc_real));
            memcpy(d + 9, data->Bd, 9 * sizeof(omc_real));
            memcpy(d + 18, data->L, 18 * sizeof(omc_real));
            m->Ad = d;
            m->Bd = d + 9;
            m->L = d + 18;
        }
    } else { /* data_in_place */
        if (m->have_S) m->S = data->S;
        if (m->cfg.observer) {
            m->Ad = data->Ad;
            m->Bd = data->Bd;
            m->L = data->L;
        }
    }
    {
        int err = omq_setup(m->qp, m->Hr, &m->cfg.qp);
        if (err == OMQ_ERR_SETTINGS) return OMC_ERR_DATA;
        if (err != OMQ_OK) return OMC_ERR_SOLVER;
    }
    omc_reset(m);
    m->ready = 1;
    return OMC_OK;
}

void omc_reset(omc_controller *m)
{
    if (!m) return;
    m->have_plan = 0;
    m->plan_fresh = 0;
    m->plan_pos = 0;
    memset(m->plan, 0, (size_t)m->nz * sizeof(omc_real));
    memset(m->s_prev, 0, 3 * sizeof(omc_real));
    memset(m->xhat, 0, 3 * sizeof(omc_real));
    memset(m->dhat, 0, 3 * sizeof(omc_real));
    memset(m->d_last, 0, 3 * sizeof(omc_real));
    m->obs_init = 0;
    memset(m->s_prev0, 0, 3 * sizeof(omc_real));
    memset(m->xhat0, 0, 3 * sizeof(omc_real));
    memset(m->dhat0, 0, 3 * sizeof(omc_real));
    m->obs_init0 = 0;
}

static omc_real sgn(omc_real a) { return (omc_real)((a > OMC_R(0.0)) - (a < OMC_R(0.0))); }

static omc_real clip(omc_real a, omc_real lim) { return a > lim ? lim : (a < -lim ? -lim : a); }

/* gr = G[:, :ncol] p[:ncol] for the nb x ld row-major G.  Three rows at a time
 * with two partial sums each: six independent add chains instead of one long
 * chain per row (the latency of the adds, not their number, is the cost). */
static void gradient(const omc_real *G, int ld, int nb, int ncol, const omc_real *p, omc_real *gr)
{
    int i = 0, j;
    for (; i + 3 <= nb; i += 3) {
        const omc_real *r0 = G + i * ld, *r1 = r0 + ld, *r2 = r1 + ld;
        omc_real a0 = OMC_R(0.0), b0 = OMC_R(0.0), a1 = OMC_R(0.0), b1 = OMC_R(0.0);
        omc_real a2 = OMC_R(0.0), b2 = OMC_R(0.0);
        for (j = 0; j + 2 <= ncol; j += 2) {
            a0 += r0[j] * p[j];
            b0 += r0[j + 1] * p[j + 1];
            a1 += r1[j] * p[j];
            b1 += r1[j + 1] * p[j + 1];
            a2 += r2[j] * p[j];
            b2 += r2[j + 1] * p[j + 1];
        }
        if (j < ncol) {
            a0 += r0[j] * p[j];
            a1 += r1[j] * p[j];
            a2 += r2[j] * p[j];
        }
        gr[i] = a0 + b0;
        gr[i + 1] = a1 + b1;
        gr[i + 2] = a2 + b2;
    }
    for (; i < nb; ++i) {
        const omc_real *r = G + i * ld;
        omc_real a = OMC_R(0.0);
        for (j = 0; j < ncol; ++j) a += r[j] * p[j];
        gr[i] = a;
    }
}

static int inputs_ok(const omc_real *a, int n)
{
    int i;
    for (i = 0; i < n; ++i)
        if (!(OMC_FABS(a[i]) <= OMC_INPUT_LIMIT)) return 0; /* also false for NaN */
    return 1;
}

/* plan = [u(k); u_c(k+1); ...] from the last solved step: U_f = Pp p + Pz U_b. */
static void refresh_plan(omc_controller *m)
{
    int i, j, nb = m->nb, np = m->np;
    if (m->plan_fresh) return;
    for (i = 0; i < 3; ++i) m->plan[i] = m->zb_last[i] + m->p_last[3 + i]; /* + u_f */
    for (i = 3; i < nb; ++i) m->plan[i] = m->zb_last[i] - m->d_last[i % 3]; /* - d_hat */
    for (i = 0; i < m->nf; ++i) {
        const omc_real *pp = m->Pp + i * np, *pz = m->Pz + i * nb;
        omc_real acc = OMC_R(0.0);
        for (j = 0; j < np; ++j) acc += pp[j] * m->p_last[j];
        for (j = 0; j < nb; ++j) acc += pz[j] * m->zb_last[j];
        m->plan[nb + i] = acc - m->d_last[i % 3];
    }
    m->plan_fresh = 1;
}

const omc_real *omc_plan(omc_controller *m)
{
    if (!m) return NULL;
    refresh_plan(m);
    return m->plan;
}

/* The robust sign (OMC_SIGN_ROBUST, docs/mpc.md "A sign that means motion"):
 * z = S x (the wheel speeds with S = G'/r); a z_i counts as moving above
 * sign_on_i and keeps its sign down to sign_off_i (hysteresis, so one stray
 * encoder count never flips it); at rest the sign of the reference's next
 * step (S xbar(k+1))_i where that is above sign_ref_i, else 0. */
static void robust_sign(omc_controller *m, const omc_real *x, const omc_real *xbar, omc_real *s,
                        omc_real *s_ref)
{
    const omc_config *c = &m->cfg;
    int i;
    for (i = 0; i < 3; ++i) {
        omc_real z, zr, sz;
        if (m->have_S) {
            const omc_real *Si = m->S + 3 * i;
            z = Si[0] * x[0] + Si[1] * x[1] + Si[2] * x[2];
            zr = Si[0] * xbar[0] + Si[1] * xbar[1] + Si[2] * xbar[2];
        } else {
            z = x[i];
            zr = xbar[i];
        }
        sz = sgn(z);
        s_ref[i] = sgn(zr); /* sgn((S xbar(k+1))_i): also the steady input's (omc_step) */
        if (sz != OMC_R(0.0) && (OMC_FABS(z) >= c->sign_on[i] ||
                          (sz == m->s_prev[i] && OMC_FABS(z) > c->sign_off[i]))) {
            s[i] = sz;           /* moving (or still moving: hysteresis) */
            m->s_prev[i] = sz;
        } else {                 /* at rest, or creeping below sign_on: the reference */
            s[i] = OMC_FABS(zr) > c->sign_ref[i] ? s_ref[i] : OMC_R(0.0);
            m->s_prev[i] = OMC_R(0.0);
        }
    }
}

/* Observer, filter form: the prediction xhat, dhat made at the last step is
 * corrected with the measured x: [xhat; dhat] += L (x - xhat).  The first
 * step takes xhat = x, dhat = 0.  d_hat is clipped to +-d_max. */
static void observer_update(omc_controller *m, const omc_real *x, omc_real *d_hat)
{
    int i;
    if (!m->obs_init) {
        for (i = 0; i < 3; ++i) {
            m->xhat[i] = x[i];
            m->dhat[i] = OMC_R(0.0);
        }
        m->obs_init = 1;
    } else {
        omc_real e[3], xn[3];
        for (i = 0; i < 3; ++i) e[i] = x[i] - m->xhat[i];
        for (i = 0; i < 3; ++i) {
            const omc_real *Lx = m->L + 3 * i, *Ld = m->L + 3 * (3 + i);
            xn[i] = m->xhat[i] + Lx[0] * e[0] + Lx[1] * e[1] + Lx[2] * e[2];
            m->dhat[i] = clip(m->dhat[i] + Ld[0] * e[0] + Ld[1] * e[1] + Ld[2] * e[2],
                              m->cfg.d_max);
        }
        for (i = 0; i < 3; ++i) m->xhat[i] = xn[i];
    }
    for (i = 0; i < 3; ++i) d_hat[i] = m->dhat[i];
}

/* Observer prediction with the u returned: x(k+1) = Ad x + Bd (u - u_f + d), the
 * model of eq. (15) with Kd s = -Bd u_f (eq. 16) and the input disturbance d. */
static void observer_predict(omc_controller *m, const omc_result *r)
{
    omc_real w[3], xn[3];
    int i;
    for (i = 0; i < 3; ++i) w[i] = r->u[i] - r->u_f[i] + m->dhat[i];
    for (i = 0; i < 3; ++i) {
        const omc_real *a = m->Ad + 3 * i, *b = m->Bd + 3 * i;
        xn[i] = a[0] * m->xhat[0] + a[1] * m->xhat[1] + a[2] * m->xhat[2] + b[0] * w[0] +
                b[1] * w[1] + b[2] * w[2];
    }
    for (i = 0; i < 3; ++i) m->xhat[i] = xn[i];
}

/* Fallback: the previous plan shifted by one step, clipped; zero once used up. */
static void apply_fallback(omc_controller *m, omc_result *r, int status)
{
    int i;
    r->status = status;
    r->fallback = 1;
    if (m->plan_pos < m->cfg.hu) m->plan_pos += 1;
    if (m->have_plan && m->plan_pos < m->cfg.hu) {
        refresh_plan(m);
        for (i = 0; i < 3; ++i) r->u[i] = clip(m->plan[3 * m->plan_pos + i], m->cfg.u_max);
    } else {
        for (i = 0; i < 3; ++i) r->u[i] = OMC_R(0.0);
    }
    for (i = 0; i < 3; ++i) {
        if (!isfinite(r->u[i])) r->u[i] = OMC_R(0.0);
        r->u_c[i] = r->u[i];
        r->u_f[i] = OMC_R(0.0);
    }
}

int omc_step(omc_controller *m, const omc_real *x, const omc_real *xbar, const omc_real *ubar,
             omc_result *r)
{
    const omc_config *c;
    int i, j, nb, np, hp, hu, qs;
    omc_real *p, s_ref[3];
    omq_info info;
    if (!m || !r) return OMC_STATUS_INVALID_INPUT;
    memset(r, 0, sizeof(*r));
    r->qp_status = -1;
    if (m->ready) { /* the state this step starts from, for omc_step_again */
        memcpy(m->s_prev0, m->s_prev, 3 * sizeof(omc_real));
        memcpy(m->xhat0, m->xhat, 3 * sizeof(omc_real));
        memcpy(m->dhat0, m->dhat, 3 * sizeof(omc_real));
        m->obs_init0 = m->obs_init;
    }
    if (!m->ready || !x || !xbar || (m->cfg.ubar_mode == OMC_UBAR_GIVEN && !ubar)) {
        apply_fallback(m, r, OMC_STATUS_INVALID_INPUT);
        return r->status;
    }
    c = &m->cfg;
    nb = m->nb;
    np = m->np;
    hp = c->hp;
    hu = c->hu;
    if (!inputs_ok(x, 3) || !inputs_ok(xbar, 3 * hp) ||
        (c->ubar_mode == OMC_UBAR_GIVEN && !inputs_ok(ubar, 3 * hu))) {
        apply_fallback(m, r, OMC_STATUS_INVALID_INPUT);
        return r->status;
    }
    p = m->p;
    /* sgn(x(k)), with the paper's sgn(0) = 0 or the reference's sign at rest */
    if (c->sign_mode == OMC_SIGN_ROBUST) {
        robust_sign(m, x, xbar, r->sgn, s_ref);
    } else {
        for (i = 0; i < 3; ++i) {
            omc_real s = sgn(x[i]);
            if (c->sign_mode == OMC_SIGN_REFERENCE && OMC_FABS(x[i]) <= c->sign_threshold[i])
                s = sgn(xbar[i]);
            r->sgn[i] = s;
        }
    }
    if (c->observer) observer_update(m, x, r->d_hat);
    /* u_f = -Bd^-1 Kd sgn(x) (eq. 16) */
    for (i = 0; i < 3; ++i) {
        omc_real uf = OMC_R(0.0);
        if (c->compensate)
            uf = m->F[3 * i] * r->sgn[0] + m->F[3 * i + 1] * r->sgn[1] + m->F[3 * i + 2] * r->sgn[2];
        p[i] = x[i];
        p[3 + i] = c->observer ? uf - r->d_hat[i] : uf; /* first move: u_f - d_hat */
        r->u_f[i] = uf;
    }
    memcpy(p + 6, xbar, (size_t)(3 * hp) * sizeof(omc_real));
    {
        omc_real *pu = p + 6 + 3 * hp;
        if (c->ubar_mode == OMC_UBAR_GIVEN) {
            memcpy(pu, ubar, (size_t)(3 * hu) * sizeof(omc_real));
        } else if (c->ubar_mode == OMC_UBAR_STEADY) {
            /* ubar(k+j) holds xbar(k+j+1) in steady state; for j = 0 it is the total
             * input u(k), so it carries the friction term when compensating, with the
             * signs of xbar(k+1) in the sign coordinates (S xbar: robust_sign made them) */
            if (c->compensate && c->sign_mode != OMC_SIGN_ROBUST)
                for (i = 0; i < 3; ++i) s_ref[i] = sgn(xbar[i]);
            for (j = 0; j < hu; ++j) {
                const omc_real *xr = xbar + 3 * j;
                for (i = 0; i < 3; ++i) {
                    omc_real a = m->Mss[3 * i] * xr[0] + m->Mss[3 * i + 1] * xr[1] +
                               m->Mss[3 * i + 2] * xr[2];
                    if (j == 0) {
                        if (c->compensate)
                            a += m->F[3 * i] * s_ref[0] + m->F[3 * i + 1] * s_ref[1] +
                                 m->F[3 * i + 2] * s_ref[2];
                        /* offset-free: the target u_s of the actual input is the nominal
                         * one minus d_hat (Pannocchia & Rawlings 2003); the slot holds the
                         * reference of u_c(k) + u_f - d_hat (p[3..5] carries -d_hat).
                         * For j >= 1 the slot is the reference of u_c(k+j) = u(k+j) +
                         * d_hat, the nominal steady input itself. */
                        if (c->observer) a -= r->d_hat[i];
                    }
                    pu[3 * j + i] = a;
                }
            }
        } else {
            memset(pu, 0, (size_t)(3 * hu) * sizeof(omc_real));
        }
        /* offset-free: u(k+j) = u_c(k+j) - d_hat for j >= 1, so the reference of
         * u_c(k+j) is ubar(k+j) + d_hat (the steady one has it already, above) */
        if (c->observer && c->ubar_mode != OMC_UBAR_STEADY)
            for (j = 1; j < hu; ++j)
                for (i = 0; i < 3; ++i) pu[3 * j + i] += r->d_hat[i];
    }
    /* reduced gradient (eq. 21 condensed) and bounds (eq. 23); with ubar = 0
     * its columns are skipped */
    gradient(m->Gr, np, nb, c->ubar_mode == OMC_UBAR_ZERO && !c->observer ? np - 3 * hu : np, p,
             m->gr);
    for (i = 0; i < 3; ++i) {
        m->lb[i] = -c->u_max - p[3 + i];
        m->ub[i] = c->u_max - p[3 + i];
    }
    for (i = 3; i < nb; ++i) {
        omc_real dh = c->observer ? r->d_hat[i % 3] : OMC_R(0.0); /* |u_c - d_hat| <= u_max */
        m->lb[i] = -c->u_max + dh;
        m->ub[i] = c->u_max + dh;
    }
    qs = omq_solve(m->qp, m->gr, m->lb, m->ub, m->zb, m->y, &info);
    r->qp_status = qs;
    r->iterations = info.iterations;
    r->prim_res = info.prim_res;
    r->dual_res = info.dual_res;
    r->gap = info.gap;
    if (qs != OMQ_SOLVED && qs != OMQ_MAX_ITER) {
        apply_fallback(m, r, qs == OMQ_INFEASIBLE ? OMC_STATUS_INFEASIBLE
                             : qs == OMQ_INVALID_INPUT ? OMC_STATUS_INVALID_INPUT
                                                      : OMC_STATUS_NUMERICAL);
        if (c->observer) observer_predict(m, r);
        return r->status;
    }
    for (i = 0; i < 3; ++i) {
        r->u_c[i] = m->zb[i];
        /* u = u_c + u_f (- d_hat offset-free: p[3..5] = u_f - d_hat); the clip only
         * removes rounding */
        r->u[i] = clip(m->zb[i] + p[3 + i], c->u_max);
    }
    if (!all_finite(r->u, 3)) {
        apply_fallback(m, r, OMC_STATUS_NUMERICAL);
        if (c->observer) observer_predict(m, r);
        return r->status;
    }
    { /* this step is the last solved one: swap the buffers instead of copying them */
        omc_real *t = m->p_last;
        m->p_last = p;
        m->p = t;
        t = m->zb_last;
        m->zb_last = m->zb;
        m->zb = t;
    }
    if (c->observer) memcpy(m->d_last, r->d_hat, 3 * sizeof(omc_real));
    m->have_plan = 1;
    m->plan_fresh = 0;
    m->plan_pos = 0;
    r->status = qs == OMQ_SOLVED ? OMC_STATUS_SOLVED : OMC_STATUS_MAX_ITER;
    if (c->observer) observer_predict(m, r);
    return r->status;
}

int omc_step_again(omc_controller *m, const omc_real *x, const omc_real *xbar,
                   const omc_real *ubar, omc_result *r)
{
    if (m && m->ready) {
        memcpy(m->s_prev, m->s_prev0, 3 * sizeof(omc_real));
        memcpy(m->xhat, m->xhat0, 3 * sizeof(omc_real));
        memcpy(m->dhat, m->dhat0, 3 * sizeof(omc_real));
        m->obs_init = m->obs_init0;
    }
    return omc_step(m, x, xbar, ubar, r);
}

int omc_nz(const omc_controller *m) { return m ? m->nz : 0; }
int omc_nb(const omc_controller *m) { return m ? m->nb : 0; }
int omc_np(const omc_controller *m) { return m ? m->np : 0; }

const char *omc_status_string(int s)
{
    switch (s) {
    case OMC_STATUS_SOLVED: return "solved";
    case OMC_STATUS_MAX_ITER: return "max_iter";
    case OMC_STATUS_INFEASIBLE: return "infeasible";
    case OMC_STATUS_NUMERICAL: return "numerical";
    case OMC_STATUS_INVALID_INPUT: return "invalid_input";
    default: return "unknown";
    }
}

const char *omc_error_string(int e)
{
    switch (e) {
    case OMC_OK: return "ok";
    case OMC_ERR_DIMENSION: return "dimension";
    case OMC_ERR_MEMORY: return "memory";
    case OMC_ERR_DATA: return "data";
    case OMC_ERR_SOLVER: return "solver";
    case OMC_ERR_NULL: return "null";
    default: return "unknown";
    }
}

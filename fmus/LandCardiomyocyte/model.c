/* LandCardiomyocyte: equations only.
 *
 * Prescribed Ca2+ transient (paper Eqs 4-5) or an external Ca2+ input, the
 * Land et al. 2017 four-state crossbridge model (six ODEs, rates in 1/s) and
 * the joint torque of the cardiomyocyte thin film (paper Eq 13). The FMI state
 * machine lives in ../framework; see README.md for the equations. */
#include <math.h>
#include <string.h>

#include "cosim_framework.h"

#define P(name) (m->d.r[VR_##name])
#define CA_SOURCE (m->d.i[VR_ca_source - INTEGER_VR_BASE])
#define PACE_SOURCE (m->d.i[VR_pace_source - INTEGER_VR_BASE])

enum { X_CaTRPN, X_B, X_W, X_S, X_zeta_w, X_zeta_s, N_X };
_Static_assert(N_X == N_STATES, "the six Land states are the table's continuous states");
/* model_do_step copies the states as one block: the variable table must list them in this order */
_Static_assert(VR_B == VR_CaTRPN + 1 && VR_W == VR_CaTRPN + 2 && VR_S == VR_CaTRPN + 3 &&
                   VR_zeta_w == VR_CaTRPN + 4 && VR_zeta_s == VR_CaTRPN + 5,
               "states must be contiguous in variables.toml");

typedef struct {
    double k_wu, k_su, k_b, A, c_w, c_s;
} Derived;

static void derived_constants(const ModelInstance *m, Derived *k)
{
    k->k_wu = P(k_uw) * (1.0 / P(r_w) - 1.0) - P(k_ws);
    k->k_su = P(k_ws) * P(r_w) * (1.0 / P(r_s) - 1.0);
    k->k_b = P(k_u) * pow(P(TRPN50), P(n_Tm)) / (1.0 - P(r_s) - (1.0 - P(r_s)) * P(r_w));
    k->A = P(A_eff) * P(r_s) / ((1.0 - P(r_s)) * P(r_w) + P(r_s));
    k->c_w = P(phi) * P(k_uw) * (1.0 - P(r_s)) * (1.0 - P(r_w)) / ((1.0 - P(r_s)) * P(r_w));
    k->c_s = P(phi) * P(k_ws) * (1.0 - P(r_s)) * P(r_w) / P(r_s);
}

/* Normalised activation alpha(t) of the prescribed transient. */
static double activation(const ModelInstance *m, double t)
{
    /* the time since this beat's start: the joint's own clock, or the master's stimulus */
    double t_local = fw_beat_time(t, PACE_SOURCE, P(T_period), P(phase_offset), P(t_stim), P(t_stim_prev));
    if (t_local <= P(tau_ttp)) {
        return 0.5 * (1.0 - cos(M_PI * t_local / P(tau_ttp)));
    }
    return exp(-(t_local - P(tau_ttp)) / P(tau_decay));
}

/* Ca2+ [uM] and alpha [1] at time t. With the external input, alpha is the input's
 * position between diastolic and systolic Ca2+, clipped to [0, 1]. */
static void calcium(const ModelInstance *m, double t, double *ca, double *alpha)
{
    if (CA_SOURCE == 1) {
        double span = P(Ca_systolic) - P(Ca_diastolic);
        double a = span > 0.0 ? (P(Ca_in) - P(Ca_diastolic)) / span : 0.0;
        *ca = P(Ca_in);
        *alpha = a < 0.0 ? 0.0 : (a > 1.0 ? 1.0 : a);
    } else {
        *alpha = activation(m, t);
        *ca = P(Ca_diastolic) + (P(Ca_systolic) - P(Ca_diastolic)) * *alpha;
    }
}

/* x^n, with the exponents of the Land parameters (n_TRPN = 2, n_Tm / 2 = 2.5) done without pow(),
 * which is most of the cost of a right-hand side. */
static double power(double x, double n)
{
    if (n == 2.0) {
        return x * x;
    }
    if (n == 2.5) {
        return x * x * sqrt(x);
    }
    return pow(x, n);
}

static double lambda_capped(double lambda) { return lambda < 1.2 ? lambda : 1.2; }

static double ca50(const ModelInstance *m, double lambda)
{
    return P(Ca50_ref) + P(beta1) * (lambda_capped(lambda) - 1.0);
}

static double h_lambda(const ModelInstance *m, double lambda)
{
    double lm = lambda_capped(lambda);
    double h = 1.0 + P(beta0) * (lm + (lm < 0.87 ? lm : 0.87) - 1.87);
    return h > 0.0 ? h : 0.0;
}

static void rhs(const ModelInstance *m, const Derived *k, double ca, const double x[N_X], double dx[N_X])
{
    const double lambda = P(lambda), dlambda_dt = P(dlambda_dt);
    const double U = 1.0 - x[X_B] - x[X_S] - x[X_W];
    const double ratio = power(ca / ca50(m, lambda), P(n_TRPN));
    /* CaTRPN^(n_Tm/2); CaTRPN can touch 0 from rounding, the cap below keeps B finite */
    const double ctn = x[X_CaTRPN] > 0.0 ? power(x[X_CaTRPN], 0.5 * P(n_Tm)) : 0.0;
    const double block = ctn > 0.01 ? 1.0 / ctn : 100.0; /* min(100, CaTRPN^(-n_Tm/2)) */
    const double zs = x[X_zeta_s];
    const double gamma_wu = P(gamma_w) * fabs(x[X_zeta_w]);
    const double gamma_su = P(gamma_s) * (zs > 0.0 ? zs : (zs < -1.0 ? -zs - 1.0 : 0.0));

    dx[X_CaTRPN] = P(k_TRPN) * (ratio * (1.0 - x[X_CaTRPN]) - x[X_CaTRPN]);
    dx[X_B] = k->k_b * block * U - P(k_u) * ctn * x[X_B];
    dx[X_W] = P(k_uw) * U - (k->k_wu + P(k_ws) + gamma_wu) * x[X_W];
    dx[X_S] = P(k_ws) * x[X_W] - (k->k_su + gamma_su) * x[X_S];
    dx[X_zeta_w] = k->A * dlambda_dt - k->c_w * x[X_zeta_w];
    dx[X_zeta_s] = k->A * dlambda_dt - k->c_s * x[X_zeta_s];
}

void model_outputs(ModelInstance *m)
{
    double ca, alpha, t_active;
    calcium(m, m->d.time, &ca, &alpha);
    t_active = h_lambda(m, P(lambda)) * (P(T_ref) / P(r_s)) *
               ((P(zeta_s) + 1.0) * P(S) + P(zeta_w) * P(W));
    P(Ca) = ca;
    P(alpha) = alpha;
    P(T_active) = t_active;
    /* kPa -> Pa once, here: tau [N.m] = T [Pa] * A [m2] * d [m] */
    P(tau) = P(tau_sign) * (1e3 * t_active) * P(A_film) * P(moment_arm) * pow(alpha, P(gamma_exp)) * P(gain);
}

int model_validate(ModelInstance *m)
{
    int problems = 0;
    FW_CHECK(P(T_ref) >= 0.0, T_ref, "must be >= 0");
    FW_CHECK(P(tau_ttp) > 0.0, tau_ttp, "must be > 0");
    FW_CHECK(P(tau_decay) > 0.0, tau_decay, "must be > 0");
    FW_CHECK(P(T_period) > P(tau_ttp), T_period, "must be > tau_ttp");
    FW_CHECK(P(Ca_diastolic) >= 0.0, Ca_diastolic, "must be >= 0");
    FW_CHECK(P(Ca_systolic) >= P(Ca_diastolic), Ca_systolic, "must be >= Ca_diastolic");
    FW_CHECK(P(A_film) >= 0.0, A_film, "must be >= 0");
    FW_CHECK(P(moment_arm) >= 0.0, moment_arm, "must be >= 0");
    FW_CHECK(P(gamma_exp) >= 0.0, gamma_exp, "must be >= 0");
    FW_CHECK(P(k_TRPN) > 0.0, k_TRPN, "must be > 0");
    FW_CHECK(P(n_TRPN) > 0.0, n_TRPN, "must be > 0");
    FW_CHECK(P(Ca50_ref) > 0.0, Ca50_ref, "must be > 0");
    FW_CHECK(P(TRPN50) > 0.0 && P(TRPN50) < 1.0, TRPN50, "must be in (0, 1)");
    FW_CHECK(P(k_u) > 0.0, k_u, "must be > 0");
    FW_CHECK(P(n_Tm) > 0.0, n_Tm, "must be > 0");
    FW_CHECK(P(k_uw) > 0.0, k_uw, "must be > 0");
    FW_CHECK(P(k_ws) > 0.0, k_ws, "must be > 0");
    FW_CHECK(P(r_w) > 0.0 && P(r_w) < 1.0, r_w, "must be in (0, 1)");
    FW_CHECK(P(r_s) > 0.0 && P(r_s) < 1.0, r_s, "must be in (0, 1)");
    FW_CHECK(P(gamma_s) >= 0.0, gamma_s, "must be >= 0");
    FW_CHECK(P(gamma_w) >= 0.0, gamma_w, "must be >= 0");
    FW_CHECK(P(phi) > 0.0, phi, "must be > 0");
    FW_CHECK(P(A_eff) > 0.0, A_eff, "must be > 0");
    FW_CHECK(P(dt_internal_max) > 0.0, dt_internal_max, "must be > 0");
    if (problems == 0) {
        Derived k;
        derived_constants(m, &k);
        FW_CHECK(k.k_wu > 0.0, k_ws, "gives k_wu = k_uw (1/r_w - 1) - k_ws <= 0");
    }
    if (PACE_SOURCE != 0 && PACE_SOURCE != 1) {
        fw_log(m, FW_ERROR, "logStatusError", "invalid parameter pace_source = %d: must be 0 or 1", (int)PACE_SOURCE);
        problems++;
    }
    if (CA_SOURCE != 0 && CA_SOURCE != 1) {
        fw_log(m, FW_ERROR, "logStatusError", "invalid parameter ca_source = %d: must be 0 or 1", (int)CA_SOURCE);
        problems++;
    }
    return problems;
}

/* Closed-form steady state at constant Ca and lambda (docs/land2017.md). */
static void steady_state(const ModelInstance *m, double ca, double x[N_X])
{
    Derived k;
    double r, ctn, block, wu, su, bu, u;
    derived_constants(m, &k);
    r = pow(ca / ca50(m, P(lambda)), P(n_TRPN));
    x[X_CaTRPN] = r / (1.0 + r);
    ctn = pow(x[X_CaTRPN], 0.5 * P(n_Tm));
    block = ctn > 0.01 ? 1.0 / ctn : 100.0;
    wu = P(k_uw) / (k.k_wu + P(k_ws));
    su = P(k_ws) * wu / k.k_su;
    if (ctn <= 0.0) { /* no Ca2+ bound: every crossbridge blocked */
        memset(x, 0, N_X * sizeof(double));
        x[X_B] = 1.0;
        return;
    }
    bu = (k.k_b / P(k_u)) * block / ctn;
    u = 1.0 / (1.0 + bu + wu + su);
    x[X_B] = bu * u;
    x[X_W] = wu * u;
    x[X_S] = su * u;
    x[X_zeta_w] = 0.0;
    x[X_zeta_s] = 0.0;
}

void model_initialize(ModelInstance *m)
{
    static const int state_vr[N_X] = {VR_CaTRPN, VR_B, VR_W, VR_S, VR_zeta_w, VR_zeta_s};
    double x[N_X];
    int j;
    /* the diastolic state, or the one the external Ca2+ input holds */
    steady_state(m, CA_SOURCE == 1 ? P(Ca_in) : P(Ca_diastolic), x);
    for (j = 0; j < N_X; j++) {
        if (!m->d.user_set[state_vr[j]]) {
            m->d.r[state_vr[j]] = x[j];
        }
    }
    model_outputs(m);
}

/* An upper bound of the fastest decay rate [1/s] of the six states at x: each state's own decay
 * coefficient (the equations are linear in each state), with U's dependence on B and W counted
 * where it feeds back. RK4 is stable for rate * h < 2.78; the step keeps rate * h <= RK4_RATE_STEP. */
#define RK4_RATE_STEP 1.5
static double fastest_rate(const ModelInstance *m, const Derived *k, double ca, const double x[N_X])
{
    const double ratio = power(ca / ca50(m, P(lambda)), P(n_TRPN));
    const double ctn = x[X_CaTRPN] > 0.0 ? power(x[X_CaTRPN], 0.5 * P(n_Tm)) : 0.0;
    const double block = ctn > 0.01 ? 1.0 / ctn : 100.0;
    const double zs = x[X_zeta_s];
    const double rates[N_X] = {
        P(k_TRPN) * (ratio + 1.0),
        k->k_b * block + P(k_u) * ctn,
        P(k_uw) + k->k_wu + P(k_ws) + P(gamma_w) * fabs(x[X_zeta_w]),
        k->k_su + P(gamma_s) * (zs > 0.0 ? zs : (zs < -1.0 ? -zs - 1.0 : 0.0)),
        k->c_w,
        k->c_s,
    };
    double r = 0.0;
    int j;
    for (j = 0; j < N_X; j++) {
        r = rates[j] > r ? rates[j] : r;
    }
    return r;
}

FwStatus model_do_step(ModelInstance *m, double h)
{
    Derived k;
    double x[N_X], k1[N_X], k2[N_X], k3[N_X], k4[N_X], xt[N_X];
    double ca, alpha, t0 = m->d.time, h_max = P(dt_internal_max), rate;
    int n, step, j;
    double dt;

    derived_constants(m, &k);
    memcpy(x, &m->d.r[VR_CaTRPN], sizeof(x)); /* states are contiguous in the table */
    /* the fastest rate over the step: at its start, with the Ca2+ of the transient's peak (the rates
     * grow with Ca); the internal step stays inside RK4's accurate range */
    calcium(m, t0, &ca, &alpha);
    rate = fastest_rate(m, &k, ca > P(Ca_systolic) ? ca : P(Ca_systolic), x);
    if (rate * h_max > RK4_RATE_STEP) {
        h_max = RK4_RATE_STEP / rate;
    }
    n = (int)ceil(h / h_max - 1e-9);
    if (n < 1) {
        n = 1;
    }
    dt = h / n;

    /* classical RK4; inputs are held over the communication step */
    for (step = 0; step < n; step++) {
        double t = t0 + step * dt;
        calcium(m, t, &ca, &alpha);
        rhs(m, &k, ca, x, k1);
        for (j = 0; j < N_X; j++) xt[j] = x[j] + 0.5 * dt * k1[j];
        calcium(m, t + 0.5 * dt, &ca, &alpha);
        rhs(m, &k, ca, xt, k2);
        for (j = 0; j < N_X; j++) xt[j] = x[j] + 0.5 * dt * k2[j];
        rhs(m, &k, ca, xt, k3);
        for (j = 0; j < N_X; j++) xt[j] = x[j] + dt * k3[j];
        calcium(m, t + dt, &ca, &alpha);
        rhs(m, &k, ca, xt, k4);
        for (j = 0; j < N_X; j++) x[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
    }
    for (j = 0; j < N_X; j++) {
        if (!isfinite(x[j])) {
            fw_log(m, FW_ERROR, "logStatusError",
                   "state %s became %g in the step from t = %.9g s to %.9g s (lambda = %g, dlambda_dt = %g 1/s)",
                   REAL_NAMES[VR_CaTRPN + j], x[j], t0, t0 + h, P(lambda), P(dlambda_dt));
            return FW_ERROR;
        }
    }
    memcpy(&m->d.r[VR_CaTRPN], x, sizeof(x));
    m->d.time = t0 + h;
    model_outputs(m);
    return FW_OK;
}

/* Model exchange: the right-hand side at d.time with the inputs as set. */
void model_derivatives(ModelInstance *m, double dx[])
{
    Derived k;
    double ca, alpha, x[N_X];
    derived_constants(m, &k);
    calcium(m, m->d.time, &ca, &alpha);
    memcpy(x, &m->d.r[VR_CaTRPN], sizeof(x));
    rhs(m, &k, ca, x, dx);
}

/* The prescribed transient has a kink at each peak (t_local = tau_ttp) and a small jump at each beat
 * start (the decay restarts from exp(-(T - tau_ttp) / tau_decay)); both are time events. */
double model_next_event_time(const ModelInstance *m)
{
    const double t = m->d.time, T = P(T_period), eps = 1e-12 * fmax(1.0, fabs(t));
    double beat;
    if (CA_SOURCE == 1) {
        return INFINITY; /* the external Ca2+ changes only at communication points */
    }
    if (PACE_SOURCE == 1) { /* the master's stimulus, and the peak tau_ttp after it */
        return fw_next_stimulus_event(t, P(t_stim), P(tau_ttp));
    }
    beat = P(phase_offset) + floor((t - P(phase_offset)) / T) * T;
    if (beat + P(tau_ttp) > t + eps) {
        return beat + P(tau_ttp);
    }
    if (beat + T > t + eps) {
        return beat + T;
    }
    return beat + T + P(tau_ttp);
}

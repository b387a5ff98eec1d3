/* Heli3DofController in C: the attitude autopilot of Section 3 with the adaptive
 * super-twisting law (mode 1) or the PID baseline (mode 2), the twin of
 * helicosim.core.autopilot / laws / filters and of controller_fmu/heli3dof_controller.py.
 *
 * Per sample T_e (the communication step, SPEC §2 steps 1-9): rates from the encoder
 * angles (filtered differentiator) or the rate inputs; errors and the per-axis laws, ASTW
 * (20)-(22) or PID (32); virtual controls (24); gravity compensation (16); the pitch-reference
 * limit |nu1| <= |nu2| cos(eps) tan(theta_d_max) (SPEC §2 step 5); u1 and theta_d* (12)-(15)
 * of the limited nu1; the pitch reference filter (Fig. 4); u2 (24); the voltages (31), saturated,
 * with the integrators that push a saturated motor further held for the sample. Not in the
 * paper, off by default: the differential-priority allocation (allocation = 2) and the
 * saturation-aware adaptation (adapt_hold_saturated), as in autopilot.py.
 *
 * Every expression is written in the operation order of the Python code (pow() where it
 * writes **, the same summation order in the matrix exponential), so that, compiled
 * without contraction or fast-math, both give the same numbers.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "model.h"

#define PI 3.141592653589793
#define ASTW_MODE 1
#define PID_MODE 2
#define PAPER_ALLOCATION 1
#define PRIORITY_ALLOCATION 2
/* laws.ALPHA_ROUNDOFF and filters.T_REL_TOL */
#define ALPHA_ROUNDOFF 1e-9
#define T_REL_TOL 1e-9

/* -- sampled second-order filter y'' = w^2 (u - y) - 2 zeta w y' (filters.py) ------------- */
typedef struct {
    double omega, zeta, y, y_dot;
    int has_T;
    double T, phi[3][3];
} Filter;

static void matmul3(const double a[3][3], const double b[3][3], double out[3][3]) {
    double r[3][3];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            double s = 0.0; /* sum() starts at 0 */
            for (int k = 0; k < 3; k++) s = s + a[i][k] * b[k][j];
            r[i][j] = s;
        }
    memcpy(out, r, sizeof r);
}

/* Matrix exponential of a 3x3 matrix: scaling and squaring, Taylor order 16 (expm3). */
static void expm3(const double m[3][3], double result[3][3]) {
    double norm = 0.0;
    for (int i = 0; i < 3; i++) {
        double s = 0.0;
        for (int j = 0; j < 3; j++) s = s + fabs(m[i][j]);
        if (i == 0 || s > norm) norm = s;
    }
    int squarings = 0;
    if (norm > 0.5) {
        squarings = (int)ceil(log2(norm)) + 1;
        if (squarings < 0) squarings = 0;
    }
    double scale = pow(2.0, (double)-squarings);
    double a[3][3], term[3][3];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            a[i][j] = m[i][j] * scale;
            result[i][j] = term[i][j] = i == j ? 1.0 : 0.0;
        }
    for (int k = 1; k <= 16; k++) {
        matmul3(term, a, term);
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) {
                term[i][j] = term[i][j] / (double)k;
                result[i][j] = result[i][j] + term[i][j];
            }
    }
    for (int s = 0; s < squarings; s++) matmul3(result, result, result);
}

static void filter_init(Filter *f, double omega, double zeta) {
    memset(f, 0, sizeof *f);
    f->omega = omega, f->zeta = zeta;
}

static void filter_reset(Filter *f, double y, double y_dot) { f->y = y, f->y_dot = y_dot; }

static double filter_acceleration(const Filter *f, double u) {
    double w = f->omega;
    return w * w * (u - f->y) - 2.0 * f->zeta * w * f->y_dot;
}

static const double (*filter_transition(Filter *f, double T))[3] {
    if (!f->has_T || (f->T != T && !(fabs(T - f->T) <= T_REL_TOL * f->T))) {
        double w = f->omega, z = f->zeta;
        double aug[3][3] = {{0.0, T, 0.0}, {-w * w * T, -2.0 * z * w * T, w * w * T}, {0.0, 0.0, 0.0}};
        expm3(aug, f->phi);
        f->T = T, f->has_T = 1;
    }
    return (const double (*)[3])f->phi;
}

/* Advance by T [s] with the input u held (exact). */
static void filter_advance(Filter *f, double u, double T) {
    const double (*e)[3] = filter_transition(f, T);
    double y = f->y, yd = f->y_dot;
    f->y = e[0][0] * y + e[0][1] * yd + e[0][2] * u;
    f->y_dot = e[1][0] * y + e[1][1] * yd + e[1][2] * u;
}

/* -- per-axis laws (laws.py) -------------------------------------------------------------- */
typedef struct {
    int mode;
    /* ASTW (20)-(22): lam [1/s], c_alpha [1/s], c_beta [1], mu [rad/s], alpha_m [1] */
    double lam, c_alpha, c_beta, mu, alpha_m;
    /* PID (32): omega [rad/s], zeta [1], a_i_max [rad/s2]; K_p, K_d, K_i per unit of J/L */
    double omega, zeta, a_i_max, K_p, K_d, K_i;
    /* state: alpha [1], z [rad/s2], sigma [rad/s] (ASTW); integral [rad.s], e [rad] (PID) */
    double alpha, z, sigma, integral, e;
} Law;

static double sgn(double x) { return x > 0.0 ? 1.0 : (x < 0.0 ? -1.0 : 0.0); }

static void law_reset(Law *l) {
    if (l->mode == ASTW_MODE) {
        l->alpha = l->alpha_m; /* alpha(0) = alpha_m */
        l->z = 0.0;
        l->sigma = 0.0;
    } else {
        l->integral = 0.0;
        l->sigma = 0.0;
        l->e = 0.0;
    }
}

/* Acceleration demand [rad/s2] from the error e [rad] and its rate [rad/s]. */
static double law_output(Law *l, double e, double e_dot) {
    if (l->mode == ASTW_MODE) {
        l->sigma = e_dot + l->lam * e; /* (22) */
        double s = l->sigma;
        double w = -l->alpha * sqrt(fabs(s)) * sgn(s) + l->z; /* (20) */
        return w - l->lam * e_dot;                           /* (24) */
    }
    l->e = e;
    l->sigma = e_dot + l->lam * e;
    return -(l->K_p * e + l->K_d * e_dot) + l->K_i * l->integral; /* (32) */
}

static double law_integrator_direction(const Law *l) {
    return l->mode == ASTW_MODE ? -sgn(l->sigma) : -sgn(l->e);
}

/* hold: the integrator holds; hold_gain_increase: alpha (21) may not grow in this sample */
static void law_commit(Law *l, double T_e, int hold, int hold_gain_increase) {
    if (l->mode == ASTW_MODE) {
        double s = l->sigma;
        if (!hold) l->z -= T_e * 0.5 * (l->c_beta * l->alpha) * sgn(s); /* (20), beta = c_beta alpha (21) */
        double d_alpha;
        if (l->alpha > l->alpha_m * (1.0 + ALPHA_ROUNDOFF)) /* (21) */
            d_alpha = T_e * l->c_alpha * sgn(fabs(s) - l->mu);
        else
            d_alpha = T_e * l->alpha_m;
        if (!(hold_gain_increase && d_alpha > 0.0)) l->alpha += d_alpha;
        return;
    }
    if (hold) return;
    double limit = l->a_i_max / l->K_i;
    double value = l->integral - T_e * l->e;
    double lo = value < limit ? value : limit; /* min(limit, value) */
    l->integral = lo > -limit ? lo : -limit;   /* max(-limit, ...) */
}

/* -- the autopilot (autopilot.py) ----------------------------------------------------------- */
typedef struct {
    int mode, use_rate_inputs, prefilter, adapt_hold_saturated, allocation;
    double theta_d_max, tan_theta_d_max, K_F, V_max;
    double k_psi, k_eps, g_comp, k_th; /* J_psi/L_a, J_eps/L_a, G/L_a, J_theta/L_h */
    Law law[3];                        /* psi, eps, theta */
    Filter theta_filter, rate_est[3], ref_filters[2];
    int initialized, has_T_e;
    double T_e;
    double theta_cmd, Vf_raw, Vb_raw, nu1, nu2; /* computed, committed at the end of the sample */
    int saturated;                              /* a voltage (31) exceeds V_max, idem */
} ModelState;

enum { PSI, EPS, THETA };

size_t model_state_size(void) { return sizeof(ModelState); }

static double saturate(double value, double limit) {
    return value > limit ? limit : (value < -limit ? -limit : value);
}

#define FAIL(...) do { snprintf(msg, MODEL_MSG_SIZE, __VA_ARGS__); return 1; } while (0)
#define POSITIVE(what, name, value) \
    if (!((value) > 0.0 && isfinite(value))) FAIL(what " %s = %s must be finite and > 0", name, NUM(value))

int model_setup(void *state, const double *v, char *msg) {
    ModelState *m = (ModelState *)state;
    memset(m, 0, sizeof *m);
    /* Autopilot.__init__ */
    const char *positive[] = {"K_F", "L_a", "L_h", "J_eps", "J_theta", "J_psi", "V_max", "theta_d_max",
                              "rate_cutoff"};
    const unsigned positive_vr[] = {VR_K_F, VR_L_a, VR_L_h, VR_J_eps, VR_J_theta, VR_J_psi, VR_V_max,
                                    VR_theta_d_max, VR_rate_cutoff};
    for (size_t i = 0; i < sizeof positive / sizeof positive[0]; i++)
        POSITIVE("controller parameter", positive[i], v[positive_vr[i]]);
    m->mode = (int)v[VR_mode];
    m->use_rate_inputs = v[VR_use_rate_inputs] != 0.0;
    m->prefilter = v[VR_prefilter] != 0.0;
    m->adapt_hold_saturated = v[VR_adapt_hold_saturated] != 0.0;
    m->allocation = (int)v[VR_allocation];
    if (m->allocation != PAPER_ALLOCATION && m->allocation != PRIORITY_ALLOCATION)
        FAIL("allocation = %d: expected 1 (paper) or 2 (differential priority)", m->allocation);
    m->theta_d_max = v[VR_theta_d_max], m->K_F = v[VR_K_F], m->V_max = v[VR_V_max];
    if (!(m->theta_d_max <= 0.5 * PI))
        FAIL("controller parameter theta_d_max = %s must be <= pi/2", NUM(m->theta_d_max));
    m->tan_theta_d_max = tan(m->theta_d_max); /* step 5 */
    /* make_laws: (psi, eps, theta) */
    static const char *axis[3] = {"psi", "eps", "theta"};
    if (m->mode == ASTW_MODE) {
        const unsigned vr[3][5] = {
            {VR_lambda_psi, VR_c_alpha_psi, VR_c_beta_psi, VR_mu_psi, VR_alpha_m_psi},
            {VR_lambda_eps, VR_c_alpha_eps, VR_c_beta_eps, VR_mu_eps, VR_alpha_m_eps},
            {VR_lambda_theta, VR_c_alpha_theta, VR_c_beta_theta, VR_mu_theta, VR_alpha_m_theta}};
        static const char *names[5] = {"lam", "c_alpha", "c_beta", "mu", "alpha_m"};
        for (int a = 0; a < 3; a++) {
            for (int k = 0; k < 5; k++) POSITIVE("ASTW parameter", names[k], v[vr[a][k]]);
            Law *l = &m->law[a];
            l->mode = ASTW_MODE;
            l->lam = v[vr[a][0]], l->c_alpha = v[vr[a][1]], l->c_beta = v[vr[a][2]];
            l->mu = v[vr[a][3]], l->alpha_m = v[vr[a][4]];
        }
    } else if (m->mode == PID_MODE) {
        const unsigned vr[3][3] = {{VR_omega_psi, VR_zeta_psi, VR_lambda_psi},
                                   {VR_omega_eps, VR_zeta_eps, VR_lambda_eps},
                                   {VR_omega_theta, VR_zeta_theta, VR_lambda_theta}};
        for (int a = 0; a < 3; a++) {
            double omega = v[vr[a][0]], zeta = v[vr[a][1]];
            POSITIVE("PID parameter", "omega", omega);
            POSITIVE("PID parameter", "zeta", zeta);
            POSITIVE("PID parameter", "a_i_max", v[VR_a_i_max]);
            Law *l = &m->law[a];
            l->mode = PID_MODE;
            l->omega = omega, l->zeta = zeta, l->a_i_max = v[VR_a_i_max], l->lam = v[vr[a][2]];
            l->K_p = 3.0 * pow(omega, 2.0);
            l->K_d = 3.0 * omega;
            l->K_i = zeta * pow(omega, 3.0);
            l->alpha = 0.0;
        }
    } else {
        FAIL("mode = %d: expected 1 (ASTW) or 2 (PID)", m->mode);
    }
    (void)axis;
    double G = v[VR_g] * (v[VR_M_h] * v[VR_L_a] - v[VR_M_w] * v[VR_L_w]); /* (16), as the plant's (2) */
    m->k_psi = v[VR_J_psi] / v[VR_L_a];
    m->k_eps = v[VR_J_eps] / v[VR_L_a];
    m->g_comp = G / v[VR_L_a];
    m->k_th = v[VR_J_theta] / v[VR_L_h];
    /* the filters: pitch reference (Fig. 4), rate estimators (step 9), reference prefilter */
    double wc = 2.0 * PI * v[VR_rate_cutoff];
    const struct { Filter *f; double omega, zeta; } filters[] = {
        {&m->theta_filter, v[VR_omega_f], v[VR_zeta_f]}, {&m->rate_est[0], wc, v[VR_rate_zeta]},
        {&m->rate_est[1], wc, v[VR_rate_zeta]},         {&m->rate_est[2], wc, v[VR_rate_zeta]},
        {&m->ref_filters[0], v[VR_omega_pf], v[VR_zeta_pf]}, {&m->ref_filters[1], v[VR_omega_pf], v[VR_zeta_pf]}};
    for (size_t i = 0; i < sizeof filters / sizeof filters[0]; i++) {
        POSITIVE("filter", "frequency omega", filters[i].omega);
        POSITIVE("filter", "damping zeta", filters[i].zeta);
        filter_init(filters[i].f, filters[i].omega, filters[i].zeta);
    }
    /* Autopilot.reset */
    for (int a = 0; a < 3; a++) law_reset(&m->law[a]);
    filter_reset(&m->theta_filter, 0.0, 0.0);
    m->initialized = 0;
    m->has_T_e = 0;
    return 0;
}

/* Start the estimators at the first measurement and the prefilter at the reference. */
static void initialize(ModelState *m, const double *v) {
    filter_reset(&m->rate_est[0], v[VR_eps_meas], 0.0);
    filter_reset(&m->rate_est[1], v[VR_theta_meas], 0.0);
    filter_reset(&m->rate_est[2], v[VR_psi_meas], 0.0);
    filter_reset(&m->ref_filters[0], v[VR_eps_ref], 0.0);
    filter_reset(&m->ref_filters[1], v[VR_psi_ref], 0.0);
    m->initialized = 1;
}

/* Autopilot.compute: the outputs for the inputs in v, written into v; the laws' sigma and
 * the pending commit values are updated, nothing else. */
static void compute(ModelState *m, double *v) {
    if (!m->initialized) initialize(m, v);
    double eps_d, deps_d, ddeps_d, psi_d, dpsi_d, ddpsi_d;
    if (!m->prefilter) {
        eps_d = v[VR_eps_ref], deps_d = v[VR_eps_ref_dot], ddeps_d = v[VR_eps_ref_ddot];
        psi_d = v[VR_psi_ref], dpsi_d = v[VR_psi_ref_dot], ddpsi_d = v[VR_psi_ref_ddot];
    } else {
        const Filter *fe = &m->ref_filters[0], *fp = &m->ref_filters[1];
        eps_d = fe->y, deps_d = fe->y_dot, ddeps_d = filter_acceleration(fe, v[VR_eps_ref]);
        psi_d = fp->y, dpsi_d = fp->y_dot, ddpsi_d = filter_acceleration(fp, v[VR_psi_ref]);
    }
    double deps, dth, dpsi;
    if (m->use_rate_inputs)
        deps = v[VR_eps_dot], dth = v[VR_theta_dot], dpsi = v[VR_psi_dot];
    else
        deps = m->rate_est[0].y_dot, dth = m->rate_est[1].y_dot, dpsi = m->rate_est[2].y_dot;
    double eps = v[VR_eps_meas], th = v[VR_theta_meas], psi = v[VR_psi_meas];
    double a_psi = law_output(&m->law[PSI], psi - psi_d, dpsi - dpsi_d);
    double a_eps = law_output(&m->law[EPS], eps - eps_d, deps - deps_d);
    double v1s = m->k_psi * (a_psi + ddpsi_d);        /* (24) */
    double v2s = m->k_eps * (a_eps + ddeps_d);        /* (24) */
    double nu2 = v2s + m->g_comp * cos(eps);          /* (16) */
    /* (16), step 5: limit_nu1, |nu1| <= |nu2| cos(eps) tan(theta_d_max) */
    double nu1 = saturate(v1s, fabs(nu2) * fabs(cos(eps)) * m->tan_theta_d_max);
    /* decouple (12)-(15) */
    double ce = cos(eps);
    double S = sgn(nu2);                                        /* (13) */
    double u1 = S * sqrt(nu1 * nu1 / (ce * ce) + nu2 * nu2);    /* (12) */
    double theta_star = nu2 != 0.0 ? atan(nu1 / (ce * nu2))     /* (15) */
                                   : sgn(nu1) * 0.5 * PI;
    /* (15) of the limited nu1 is within +-theta_d_max; its rounding may pass it by an ulp */
    double theta_cmd = saturate(theta_star, m->theta_d_max);
    const Filter *tf = &m->theta_filter;
    double th_d = tf->y, dth_d = tf->y_dot, ddth_d = filter_acceleration(tf, theta_cmd); /* Fig. 4 */
    double a_th = law_output(&m->law[THETA], th - th_d, dth - dth_d);
    double u2 = m->k_th * (a_th + ddth_d); /* (24) */
    double Vf_raw = (u1 + u2) / (2.0 * m->K_F), Vb_raw = (u1 - u2) / (2.0 * m->K_F); /* (31) */
    int saturated = saturate(Vf_raw, m->V_max) != Vf_raw || saturate(Vb_raw, m->V_max) != Vb_raw;
    double Vf_a = Vf_raw, Vb_a = Vb_raw;
    if (saturated && m->allocation == PRIORITY_ALLOCATION) {
        /* allocate_priority: u2 kept within 2 K_F V_max, u1 shrunk to the margin left */
        double U = 2.0 * m->K_F * m->V_max;
        double u2a = saturate(u2, U);
        double u1a = saturate(u1, U - fabs(u2a));
        Vf_a = (u1a + u2a) / (2.0 * m->K_F), Vb_a = (u1a - u2a) / (2.0 * m->K_F); /* (31) */
    }
    m->theta_cmd = theta_cmd, m->Vf_raw = Vf_raw, m->Vb_raw = Vb_raw, m->nu1 = nu1, m->nu2 = nu2;
    m->saturated = saturated;
    v[VR_Vf] = saturate(Vf_a, m->V_max);
    v[VR_Vb] = saturate(Vb_a, m->V_max);
    v[VR_theta_d] = th_d;
    v[VR_u1] = u1;
    v[VR_u2] = u2;
    v[VR_sigma_eps] = m->law[EPS].sigma;
    v[VR_sigma_theta] = m->law[THETA].sigma;
    v[VR_sigma_psi] = m->law[PSI].sigma;
    v[VR_alpha_eps] = m->law[EPS].alpha;
    v[VR_alpha_theta] = m->law[THETA].alpha;
    v[VR_alpha_psi] = m->law[PSI].alpha;
}

/* Autopilot._holds and commit: hold an integrator if it pushes into a saturated motor. */
static void commit(ModelState *m, double T_e) {
    double V_max = m->V_max;
    double sat[2] = {m->Vf_raw > V_max ? 1.0 : (m->Vf_raw < -V_max ? -1.0 : 0.0),
                     m->Vb_raw > V_max ? 1.0 : (m->Vb_raw < -V_max ? -1.0 : 0.0)};
    int hold[3] = {0, 0, 0};
    if (!(sat[0] == 0.0 && sat[1] == 0.0)) {
        double S = sgn(m->nu2);
        /* sign of d(V_f), d(V_b) per unit increase of each axis demand */
        double effect[3][2] = {{S * sgn(m->nu1), S * sgn(m->nu1)}, /* psi, via |nu1| in (12) */
                               {S != 0.0 ? 1.0 : 0.0, S != 0.0 ? 1.0 : 0.0}, /* eps, via nu2 in (12) */
                               {1.0, -1.0}};                                   /* theta, via u2 in (31) */
        for (int a = 0; a < 3; a++) {
            double d = law_integrator_direction(&m->law[a]);
            hold[a] = d * effect[a][0] * sat[0] > 0.0 || d * effect[a][1] * sat[1] > 0.0;
        }
    }
    int hold_gain = m->adapt_hold_saturated && m->saturated;
    for (int a = 0; a < 3; a++) law_commit(&m->law[a], T_e, hold[a], hold_gain);
    filter_advance(&m->theta_filter, m->theta_cmd, T_e);
}

void model_publish_initial(void *state, double *v) { compute((ModelState *)state, v); }

int model_step(void *state, double *v, double t, double T_e, char *msg) {
    ModelState *m = (ModelState *)state;
    (void)t;
    if (!(T_e > 0.0 && isfinite(T_e))) FAIL("sample time T_e = %s must be finite and > 0", NUM(T_e));
    /* a sample time within T_REL_TOL of the previous one is the previous one */
    if (m->has_T_e && fabs(T_e - m->T_e) <= T_REL_TOL * m->T_e)
        T_e = m->T_e;
    else
        m->T_e = T_e, m->has_T_e = 1;
    if (!m->initialized) initialize(m, v);
    filter_advance(&m->rate_est[0], v[VR_eps_meas], T_e);
    filter_advance(&m->rate_est[1], v[VR_theta_meas], T_e);
    filter_advance(&m->rate_est[2], v[VR_psi_meas], T_e);
    if (m->prefilter) {
        filter_advance(&m->ref_filters[0], v[VR_eps_ref], T_e);
        filter_advance(&m->ref_filters[1], v[VR_psi_ref], T_e);
    }
    compute(m, v);
    commit(m, T_e);
    return 0;
}

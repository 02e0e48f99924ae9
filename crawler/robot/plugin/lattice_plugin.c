// The crawler's lattice as a MuJoCo passive-force engine plugin ("crawler.lattice").
//
// At every mj_passive it does what the compiled mjcb_passive does (crawler/robot/callback.py,
// make_core), for a fitted bspline3 force law (fe_surrogate/law/kernel.py):
//
//   r = r0 + A q,  rdot = A qdot                         (crawler/robot/coupling.py)
//   qfrc_passive += -E A^T grad w(r) - A^T (c_bar + C_hyst(r)) rdot
//
// w is the law's cubic B-spline with its outside extension and occupancy test, minus the
// scene's linear shear tilt beta gamma (crawler/robot/scene.py, shear_biased); C_hyst is the
// hysteretic (loss-factor) damping from the exact Hessian of w, computed in the same pass as the
// gradient and turned into the damping matrix by the callback's cyclic Jacobi algorithm
// (coupling.py, hysteretic_damping_into), operation for operation; and, when the model's
// nuserdata holds it, the energy ledger is booked into mjData.userdata exactly as the callback
// books it (crawler/robot/ledger.py), including its book_only flag (set by a reader: this
// evaluation books the ledger, adds no force and clears the flag).
//
// Everything comes from the model: the custom numeric named by the instance's config
// attribute "numeric" (default "crawler_lattice") holds, as doubles, a header
//
//   [0] layout version  [1] nv  [2] nu  [3..5] coefficient grid  [6..8] occupancy grid
//   [9..11] origin  [12..14] 1/spacing  [15..17] intervals  [18..20] lo  [21..23] hi
//   [24..26] outside stiffness  [27..29] saturation lengths  [30] shear tilt beta
//   [31] USERDATA_SIZE  [32] CONSTANTS_SIZE  [33] NV_MAX  [34] ROLE_TANGENTIAL  [35] ROLE_NORMAL
//   [36..39] RK4 weights  [40] number of constant fields  [41] number of userdata fields
//
// then the offsets of the CONSTANTS fields (enum Constant order) and of the USERDATA fields
// (enum Userdata order) of crawler/robot/ledger.py, the model's CONSTANTS row
// (callback.py, model_constants), the spline coefficients (C order) and the occupancy (0/1).
// Written by crawler/robot/plugin/model.py. No plugin state and no per-data memory: the
// numeric is looked up by name at each call.

#include <math.h>
#include <stdio.h>
#include <string.h>

#include <mujoco/mujoco.h>

#define LAYOUT_VERSION 3
#define HEADER 42
#define JET_SIZE 10     // w, gradient, Hessian (ee, eg, ed, gg, gd, dd): kernel.py JET_SIZE
#define JACOBI_SWEEPS 32  // coupling.py _JACOBI_SWEEPS
#define MAX_DOFS 64       // most dofs of a plugin model (the book-only sink's size)
#define DEFAULT_NUMERIC "crawler_lattice"

enum Constant { K_NV, K_NU, K_TIMESTEP, K_ENERGY_SCALE, K_OFFSET, K_JACOBIAN, K_DAMPING, K_MODAL_MASS,
                K_SCALES, K_LOSS_FACTOR, K_MASS, K_DOF_DAMPING, K_DOF_ROLE, K_ACTUATOR_DOF, K_ACTUATOR_GEAR,
                K_COUNT };
enum Userdata { U_STATUS, U_BOOK_ONLY, U_TIME_PREV, U_STAGE, U_OUTSIDE_NOW, U_W, U_KE, U_W0, U_KE0, U_STEPS, U_OUTSIDE,
                U_NONFINITE, U_EL, U_LD, U_JD, U_FR, U_NRM, U_GRAV, U_OTH, U_APOS, U_ANET, U_V0, U_VPREV,
                U_FEL, U_FLD, S_EL, S_LD, S_JD, S_CON, S_BIAS, S_ACT, S_START, S_STOP,
                ACC_START, ACC_STOP, U_COUNT };

static const char* kAttributes[] = {"numeric"};

typedef struct {
  const mjtNum* h;     // header
  const mjtNum* c;     // CONSTANTS row
  const mjtNum* coef;  // (N0, N1, N2)
  const mjtNum* occ;   // (n0, n1, n2)
  int k[K_COUNT];      // CONSTANTS offsets
  int u[U_COUNT];      // USERDATA offsets
  int n1, n2, o0, o1, o2, nvmax;
} Law;

// ---------------------------------------------------------------- the force law (kernel.py)
// Every sum below runs in the order of kernel.py's evaluate_state, so the results are its bits.

// Span start of x; b[order][m] (order 0, 1, 2) the 4 basis values and derivatives on it.
static int span(double x, double origin, double inv_h, int n_int, double b[3][4]) {
  double u = (x - origin) * inv_h;
  double fi = floor(u);
  long i = (long)fi;
  if (i < 0) i = 0;
  else if (i > n_int - 1) i = n_int - 1;
  double t = u - (double)i;
  double s = 1.0 - t;
  double t2 = t * t;
  double h2 = inv_h * inv_h;
  b[0][0] = s * s * s / 6.0;
  b[0][1] = (3.0 * t2 * t - 6.0 * t2 + 4.0) / 6.0;
  b[0][2] = (-3.0 * t2 * t + 3.0 * t2 + 3.0 * t + 1.0) / 6.0;
  b[0][3] = t2 * t / 6.0;
  b[1][0] = -0.5 * s * s * inv_h;
  b[1][1] = (1.5 * t2 - 2.0 * t) * inv_h;
  b[1][2] = (-1.5 * t2 + t + 0.5) * inv_h;
  b[1][3] = 0.5 * t2 * inv_h;
  b[2][0] = s * h2;
  b[2][1] = (3.0 * t - 2.0) * h2;
  b[2][2] = (1.0 - 3.0 * t) * h2;
  b[2][3] = t * h2;
  return (int)i;
}

static double spring_profile(double x) {
  double a = fabs(x);
  if (a < 1.0) {
    double sh = sinh(0.5 * a);
    return 0.5 * a * a - log1p(2.0 * sh * sh);
  }
  return a * (0.5 * a - 1.0) + (log(2.0) - log1p(exp(-2.0 * a)));
}

// Sum of jet[a][b][c] over the free axes' orders {0, 1} weighted by phi^order; an axis given an
// order >= 0 is held at it (kernel.py _weighted: the outside extension's contraction).
static double weighted(const double jet[3][3][3], const double phi[3], int o0, int o1, int o2) {
  double total = 0.0;
  for (int a = 0; a < (o0 >= 0 ? 1 : 2); a++) {
    double fa = (o0 >= 0 || a == 0) ? 1.0 : phi[0];
    for (int b = 0; b < (o1 >= 0 ? 1 : 2); b++) {
      double fb = (o1 >= 0 || b == 0) ? 1.0 : phi[1];
      for (int c = 0; c < (o2 >= 0 ? 1 : 2); c++) {
        double fc = (o2 >= 0 || c == 0) ? 1.0 : phi[2];
        total += jet[o0 < 0 ? a : o0][o1 < 0 ? b : o1][o2 < 0 ? c : o2] * fa * fb * fc;
      }
    }
  }
  return total;
}

// w, its gradient and its exact Hessian at x into out[0..9] (kernel.py's contract, with the shear
// tilt); returns 1 outside the domain.
static int evaluate(const Law* law, const double x[3], double out[JET_SIZE]) {
  const mjtNum* h = law->h;
  const mjtNum *origin = h + 9, *inv_h = h + 12, *n_int = h + 15, *lo = h + 18, *hi = h + 21;
  const mjtNum *stiffness = h + 24, *saturation = h + 27;
  double p[3], d[3];
  int in_box = 1;
  for (int a = 0; a < 3; a++) {
    p[a] = fmin(fmax(x[a], lo[a]), hi[a]);
    d[a] = x[a] - p[a];
    if (d[a] != 0.0) in_box = 0;
  }
  int outside = !in_box;
  if (in_box) {
    int cells[3] = {law->o0, law->o1, law->o2}, cell[3];
    for (int a = 0; a < 3; a++) {
      long c = (long)floor((x[a] - lo[a]) / (hi[a] - lo[a]) * cells[a]);
      cell[a] = (int)(c < 0 ? 0 : (c > cells[a] - 1 ? cells[a] - 1 : c));
    }
    outside = law->occ[(cell[0] * law->o1 + cell[1]) * law->o2 + cell[2]] == 0.0;
  }

  double table[3][3][4];  // [axis][order][basis function]
  int start[3];
  for (int a = 0; a < 3; a++) start[a] = span(p[a], origin[a], inv_h[a], (int)n_int[a], table[a]);
  // jet[a][b][c] = d^(a, b, c) w at p, orders 0..2, contracted over axis 2, then 1, then 0
  double t12[4][3][3] = {{{0}}};
  for (int i = 0; i < 4; i++) {
    for (int j = 0; j < 4; j++) {
      const mjtNum* row = law->coef + ((start[0] + i) * law->n1 + start[1] + j) * law->n2 + start[2];
      double k0 = 0.0, k1 = 0.0, k2 = 0.0;
      for (int k = 0; k < 4; k++) {
        k0 += row[k] * table[2][0][k];
        k1 += row[k] * table[2][1][k];
        k2 += row[k] * table[2][2][k];
      }
      for (int ob = 0; ob < 3; ob++) {
        double tb = table[1][ob][j];
        t12[i][ob][0] += tb * k0;
        t12[i][ob][1] += tb * k1;
        t12[i][ob][2] += tb * k2;
      }
    }
  }
  double jet[3][3][3] = {{{0}}};
  for (int oa = 0; oa < 3; oa++)
    for (int i = 0; i < 4; i++) {
      double ta = table[0][oa][i];
      for (int ob = 0; ob < 3; ob++)
        for (int oc = 0; oc < 3; oc++) jet[oa][ob][oc] += ta * t12[i][ob][oc];
    }

  if (in_box) {
    out[0] = jet[0][0][0];
    out[1] = jet[1][0][0];
    out[2] = jet[0][1][0];
    out[3] = jet[0][0][1];
    out[4] = jet[2][0][0];
    out[5] = jet[1][1][0];
    out[6] = jet[1][0][1];
    out[7] = jet[0][2][0];
    out[8] = jet[0][1][1];
    out[9] = jet[0][0][2];
  } else {  // outside extension (force_law.py): saturated multilinear continuation + springs
    double phi[3], dphi[3], ddphi[3], spring[3], energy = 0.0;
    for (int a = 0; a < 3; a++) {
      double length = saturation[a];
      double y = d[a] / length;
      double th = tanh(y);
      phi[a] = length * th;
      dphi[a] = 1.0 - th * th;
      ddphi[a] = -2.0 * th * dphi[a] / length;
      energy += stiffness[a] * (length * length) * spring_profile(y);
      spring[a] = stiffness[a] * (d[a] - phi[a]);
    }
    // the first-order terms, for the gradient and the curvature
    double first[3] = {weighted(jet, phi, 1, -1, -1), weighted(jet, phi, -1, 1, -1), weighted(jet, phi, -1, -1, 1)};
    out[0] = weighted(jet, phi, -1, -1, -1) + energy;
    out[1] = first[0] * dphi[0] + spring[0];
    out[2] = first[1] * dphi[1] + spring[1];
    out[3] = first[2] * dphi[2] + spring[2];
    static const int diagonal[3] = {4, 7, 9};
    for (int a = 0; a < 3; a++) {  // curvature of the saturated first-order term and the spring if crossed
      double curvature;
      if (phi[a] != 0.0) {
        double ratio = phi[a] / saturation[a];
        curvature = ddphi[a] * first[a] + stiffness[a] * (ratio * ratio);
      } else {
        curvature = weighted(jet, phi, a == 0 ? 2 : -1, a == 1 ? 2 : -1, a == 2 ? 2 : -1);
      }
      out[diagonal[a]] = curvature;
    }
    out[5] = weighted(jet, phi, 1, 1, -1) * dphi[0] * dphi[1];
    out[6] = weighted(jet, phi, 1, -1, 1) * dphi[0] * dphi[2];
    out[8] = weighted(jet, phi, -1, 1, 1) * dphi[1] * dphi[2];
  }
  double beta = h[30];
  if (beta != 0.0) {  // the shear tilt -beta gamma (crawler/robot/scene.py shear_biased); linear: no curvature
    out[0] -= beta * x[1];
    out[2] -= beta;
  }
  return outside;
}

// ------------------------------------------------ hysteretic damping (coupling.py)

// One Jacobi rotation zeroing a[p][q] of the symmetric a, in place; v collects the rotations
// (coupling.py _rotate).
static void rotate(double a[3][3], double v[3][3], int p, int q) {
  double apq = a[p][q];
  if (apq == 0.0) return;
  double theta = (a[q][q] - a[p][p]) / (2.0 * apq);
  double t;
  if (fabs(theta) > 1e150) t = 0.5 / theta;  // theta^2 would overflow: t ~ 1 / (2 theta)
  else t = copysign(1.0, theta) / (fabs(theta) + sqrt(theta * theta + 1.0));
  double c = 1.0 / sqrt(t * t + 1.0), s = t * c;
  for (int k = 0; k < 3; k++) {
    double akp = a[k][p], akq = a[k][q];
    a[k][p] = c * akp - s * akq;
    a[k][q] = s * akp + c * akq;
  }
  for (int k = 0; k < 3; k++) {
    double apk = a[p][k], aqk = a[q][k];
    a[p][k] = c * apk - s * aqk;
    a[q][k] = s * apk + c * aqk;
  }
  for (int k = 0; k < 3; k++) {
    double vkp = v[k][p], vkq = v[k][q];
    v[k][p] = c * vkp - s * vkq;
    v[k][q] = s * vkp + c * vkq;
  }
}

// out = c_bar (3 x 3, N s m) of the loss-factor damping over the coordinates with mass > 0, from
// the Hessian entries hess[0..5] (ee, eg, ed, gg, gd, dd): coupling.py hysteretic_damping_into.
static void hysteretic_damping(const double hess[6], const mjtNum mass[3], const mjtNum scales[3],
                               double energy_scale, double loss_factor, double out[3][3]) {
  static const int entry[6][2] = {{0, 0}, {0, 1}, {0, 2}, {1, 1}, {1, 2}, {2, 2}};  // HESSIAN_ENTRIES
  double a[3][3], v[3][3], weight[3];  // weight: sqrt(m_i) s_i, 0 outside the matrix
  for (int i = 0; i < 3; i++) weight[i] = mass[i] > 0.0 ? sqrt(mass[i]) * scales[i] : 0.0;
  for (int n = 0; n < 6; n++) {
    int i = entry[n][0], j = entry[n][1];
    double value = 0.0;
    if (weight[i] > 0.0 && weight[j] > 0.0) value = energy_scale * hess[n] / (weight[i] * weight[j]);
    a[i][j] = a[j][i] = value;
  }
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++) v[i][j] = (i == j) ? 1.0 : 0.0;
  for (int sweep = 0; sweep < JACOBI_SWEEPS; sweep++) {
    double off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
    if (off <= 1e-32 * (a[0][0] * a[0][0] + a[1][1] * a[1][1] + a[2][2] * a[2][2])) break;
    rotate(a, v, 0, 1);
    rotate(a, v, 0, 2);
    rotate(a, v, 1, 2);
  }
  for (int k = 0; k < 3; k++) a[k][k] = sqrt(fabs(a[k][k]));  // |A|^(1/2) = V |L|^(1/2) V^T
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++) {
      double root = v[i][0] * a[0][0] * v[j][0] + v[i][1] * a[1][1] * v[j][1] + v[i][2] * a[2][2] * v[j][2];
      out[i][j] = loss_factor * weight[i] * weight[j] * root;
    }
}

// ---------------------------------------------------------------- the model's law

static const char* numeric_name(const mjModel* m, int instance) {
  const char* name = mj_getPluginConfig(m, instance, "numeric");
  return (name && name[0]) ? name : DEFAULT_NUMERIC;
}

// Resolve the law of `instance`; on a malformed model write why into `error` and return 0.
static int resolve(const mjModel* m, int instance, Law* law, char* error, int error_sz) {
  const char* name = numeric_name(m, instance);
  int id = mj_name2id(m, mjOBJ_NUMERIC, name);
  if (id < 0) {
    snprintf(error, error_sz, "crawler.lattice: model has no custom numeric '%s'", name);
    return 0;
  }
  const mjtNum* h = m->numeric_data + m->numeric_adr[id];
  int size = m->numeric_size[id];
  if (m->nv > MAX_DOFS) {
    snprintf(error, error_sz, "crawler.lattice: model has %d dofs, at most %d", (int)m->nv, MAX_DOFS);
    return 0;
  }
  if (size < HEADER || (int)h[0] != LAYOUT_VERSION || (int)h[1] != m->nv || (int)h[2] != m->nu ||
      (int)h[40] != K_COUNT || (int)h[41] != U_COUNT) {
    snprintf(error, error_sz, "crawler.lattice: numeric '%s' is not a layout-%d law for nv=%d, nu=%d",
             name, LAYOUT_VERSION, (int)m->nv, (int)m->nu);
    return 0;
  }
  int n0 = (int)h[3], n1 = (int)h[4], n2 = (int)h[5], o0 = (int)h[6], o1 = (int)h[7], o2 = (int)h[8];
  int expected = HEADER + K_COUNT + U_COUNT + (int)h[32] + n0 * n1 * n2 + o0 * o1 * o2;
  if (size != expected) {
    snprintf(error, error_sz, "crawler.lattice: numeric '%s' has %d values, its header says %d", name, size, expected);
    return 0;
  }
  for (int a = 0; a < 3; a++) {
    if ((int)h[15 + a] + 3 != (int)h[3 + a]) {
      snprintf(error, error_sz, "crawler.lattice: numeric '%s': %d intervals need %d coefficients on axis %d",
               name, (int)h[15 + a], (int)h[15 + a] + 3, a);
      return 0;
    }
  }
  for (int i = 0; i < K_COUNT; i++) law->k[i] = (int)h[HEADER + i];
  for (int i = 0; i < U_COUNT; i++) law->u[i] = (int)h[HEADER + K_COUNT + i];
  law->h = h;
  law->c = h + HEADER + K_COUNT + U_COUNT;
  law->coef = law->c + (int)h[32];
  law->occ = law->coef + n0 * n1 * n2;
  law->n1 = n1;
  law->n2 = n2;
  law->o0 = o0;
  law->o1 = o1;
  law->o2 = o2;
  law->nvmax = (int)h[33];
  return 1;
}

// ---------------------------------------------------------------- the ledger (callback.py)

// Add `weight` x the previous evaluation's forces (N) to the step's sums; joint damping at `dvel`.
static void accumulate(const Law* L, mjtNum* ud, double weight, const mjtNum* dvel, const mjData* d, int nv, int nu) {
  const int* u = L->u;
  const mjtNum* c = L->c;
  for (int j = 0; j < nv; j++) {
    ud[u[S_EL] + j] += weight * ud[u[U_FEL] + j];
    ud[u[S_LD] + j] += weight * ud[u[U_FLD] + j];
    ud[u[S_JD] + j] -= weight * c[L->k[K_DOF_DAMPING] + j] * dvel[j];
    ud[u[S_CON] + j] += weight * d->qfrc_constraint[j];
    ud[u[S_BIAS] + j] -= weight * d->qfrc_bias[j];
  }
  for (int i = 0; i < nu; i++) ud[u[S_ACT] + i] += weight * d->actuator_force[i] * c[L->k[K_ACTUATOR_GEAR] + i];
}

// Book the step's force sums over the displacement h (v_k + v_{k+1}) / 2 (J) and clear them.
static void book(const Law* L, mjtNum* ud, const mjtNum* qvel, int nv, int nu, double h) {
  const int* u = L->u;
  const mjtNum* c = L->c;
  double el = 0.0, ld = 0.0, jd = 0.0, fr = 0.0, nrm = 0.0, grav = 0.0, oth = 0.0;
  for (int j = 0; j < nv; j++) {
    double dq = 0.5 * h * (ud[u[U_V0] + j] + qvel[j]);
    el += ud[u[S_EL] + j] * dq;
    ld += ud[u[S_LD] + j] * dq;
    jd += ud[u[S_JD] + j] * dq;
    grav += ud[u[S_BIAS] + j] * dq;
    double work = ud[u[S_CON] + j] * dq;
    double role = c[L->k[K_DOF_ROLE] + j];
    if (role == L->h[34]) fr += work;
    else if (role == L->h[35]) nrm += work;
    else oth += work;
  }
  ud[u[U_EL]] += el;
  ud[u[U_LD]] += ld;
  ud[u[U_JD]] += jd;
  ud[u[U_FR]] += fr;
  ud[u[U_NRM]] += nrm;
  ud[u[U_GRAV]] += grav;
  ud[u[U_OTH]] += oth;
  for (int i = 0; i < nu; i++) {
    int j = (int)c[L->k[K_ACTUATOR_DOF] + i];
    double work = ud[u[S_ACT] + i] * 0.5 * h * (ud[u[U_V0] + j] + qvel[j]);
    ud[u[U_APOS] + i] += fmax(work, 0.0);
    ud[u[U_ANET] + i] += work;
  }
  ud[u[U_STEPS]] += 1.0;
  for (int k = u[S_START]; k < u[S_STOP]; k++) ud[k] = 0.0;
}

// Which force evaluation this is (make_core's docstring); books a finished step. Returns 1 if the
// ledger restarts here.
static int advance_ledger(const Law* L, mjtNum* ud, const mjData* d, int nv, int nu) {
  const int* u = L->u;
  double h = L->c[L->k[K_TIMESTEP]];
  int running = ud[u[U_STATUS]] == 1.0;
  int stage = (int)ud[u[U_STAGE]];
  double dt = d->time - ud[u[U_TIME_PREV]];
  int full = fabs(dt - h) <= 1e-6 * h, half = fabs(dt - 0.5 * h) <= 1e-6 * h, same = dt == 0.0;
  int restart = 0, starts_step = 1;
  if (running && stage == 1 && full) {
    accumulate(L, ud, 1.0, d->qvel, d, nv, nu);
    book(L, ud, d->qvel, nv, nu, h);
  } else if (running && ((half && (stage == 1 || stage == 3)) || (same && (stage == 2 || stage == 4)))) {
    accumulate(L, ud, L->h[36 + stage - 1], ud + u[U_VPREV], d, nv, nu);
    if (stage == 4) {
      book(L, ud, d->qvel, nv, nu, h);
    } else {
      ud[u[U_STAGE]] = stage + 1;
      starts_step = 0;
    }
  } else if (!(running && same && stage == 1)) {
    for (int k = u[ACC_START]; k < u[ACC_STOP]; k++) ud[k] = 0.0;
    restart = 1;
  }
  if (starts_step) {
    ud[u[U_STAGE]] = 1.0;
    for (int j = 0; j < nv; j++) ud[u[U_V0] + j] = d->qvel[j];
  }
  return restart;
}

// ---------------------------------------------------------------- one evaluation

static void lattice_passive(const Law* L, const mjModel* m, mjData* d) {
  const mjtNum* c = L->c;
  const int* k = L->k;
  const int* u = L->u;
  int nv = (int)c[k[K_NV]], nu = (int)c[k[K_NU]], nvm = L->nvmax;
  int ledger = m->nuserdata >= (int)L->h[31];
  mjtNum* ud = d->userdata;
  double out[JET_SIZE] = {0.0};  // w, gradient, Hessian: one pass
  mjtNum* qfrc = d->qfrc_passive;
  mjtNum sink[MAX_DOFS];  // a book-only evaluation's forces (nv <= MAX_DOFS: resolve)
  if (ledger && ud[u[U_BOOK_ONLY]] != 0.0) {  // a reader's ledger update at the current state
    memset(sink, 0, sizeof(sink));
    qfrc = sink;
    ud[u[U_BOOK_ONLY]] = 0.0;
  }
  int restart = ledger ? advance_ledger(L, ud, d, nv, nu) : 0;

  const mjtNum* A = c + k[K_JACOBIAN];
  double r0 = c[k[K_OFFSET]], r1 = c[k[K_OFFSET] + 1], r2 = c[k[K_OFFSET] + 2];
  double v0 = 0.0, v1 = 0.0, v2 = 0.0;
  for (int j = 0; j < nv; j++) {
    double a0 = A[j], a1 = A[nvm + j], a2 = A[2 * nvm + j];
    r0 += a0 * d->qpos[j];
    r1 += a1 * d->qpos[j];
    r2 += a2 * d->qpos[j];
    v0 += a0 * d->qvel[j];
    v1 += a1 * d->qvel[j];
    v2 += a2 * d->qvel[j];
  }
  double outside = 0.0;
  int finite = isfinite(r0) && isfinite(r1) && isfinite(r2);
  if (finite) {
    double r[3] = {r0, r1, r2};
    outside = evaluate(L, r, out) ? 1.0 : 0.0;
    finite = isfinite(out[0]) && isfinite(out[1]) && isfinite(out[2]) && isfinite(out[3]);
  }
  double e = c[k[K_ENERGY_SCALE]];
  const mjtNum *damping = c + k[K_DAMPING], *mm = c + k[K_MODAL_MASS];
  double d0 = damping[0] * v0, d1 = damping[1] * v1, d2 = damping[2] * v2;
  if (finite && ((mm[0] > 0.0 && v0 != 0.0) || (mm[1] > 0.0 && v1 != 0.0) || (mm[2] > 0.0 && v2 != 0.0))) {
    // hysteretic damping (coupling.py) from the Hessian of the same pass
    double cb[3][3];
    hysteretic_damping(out + 4, mm, c + k[K_SCALES], e, c[k[K_LOSS_FACTOR]], cb);
    d0 += cb[0][0] * v0 + cb[0][1] * v1 + cb[0][2] * v2;
    d1 += cb[1][0] * v0 + cb[1][1] * v1 + cb[1][2] * v2;
    d2 += cb[2][0] * v0 + cb[2][1] * v1 + cb[2][2] * v2;
  }
  double ke = 0.0;
  for (int j = 0; j < nv; j++) {
    double a0 = A[j], a1 = A[nvm + j], a2 = A[2 * nvm + j];
    double fel = finite ? -e * (a0 * out[1] + a1 * out[2] + a2 * out[3]) : 0.0;
    double fld = -(a0 * d0 + a1 * d1 + a2 * d2);
    qfrc[j] += fel + fld;
    if (ledger) {
      ud[u[U_FEL] + j] = fel;
      ud[u[U_FLD] + j] = fld;
      ud[u[U_VPREV] + j] = d->qvel[j];
      ke += 0.5 * c[k[K_MASS] + j] * d->qvel[j] * d->qvel[j];
    }
  }
  if (!ledger) return;
  if (finite) ud[u[U_W]] = e * out[0];
  else ud[u[U_NONFINITE]] += 1.0;
  ud[u[U_KE]] = ke;
  if (restart) {
    ud[u[U_W0]] = ud[u[U_W]];
    ud[u[U_KE0]] = ke;
    ud[u[U_STATUS]] = 1.0;
  }
  ud[u[U_TIME_PREV]] = d->time;
  ud[u[U_OUTSIDE_NOW]] = outside;
  ud[u[U_OUTSIDE]] += outside;
}

// ---------------------------------------------------------------- the plugin

static int lattice_nstate(const mjModel* m, int instance) { return 0; }

static int lattice_init(const mjModel* m, mjData* d, int instance) {
  Law law;
  char error[256];
  if (!resolve(m, instance, &law, error, sizeof(error))) {
    mju_warning("%s", error);
    return -1;
  }
  return 0;
}

static void lattice_reset(const mjModel* m, mjtNum* plugin_state, void* plugin_data, int instance) {}

static void lattice_compute(const mjModel* m, mjData* d, int instance, int capability_bit) {
  if (!(capability_bit & mjPLUGIN_PASSIVE)) return;
  Law law;
  char error[256];
  if (!resolve(m, instance, &law, error, sizeof(error))) {
    mju_error("%s", error);
    return;
  }
  lattice_passive(&law, m, d);
}

mjPLUGIN_LIB_INIT(crawler_lattice) {
  mjpPlugin plugin;
  mjp_defaultPlugin(&plugin);
  plugin.name = "crawler.lattice";
  plugin.capabilityflags |= mjPLUGIN_PASSIVE;
  plugin.nattribute = sizeof(kAttributes) / sizeof(kAttributes[0]);
  plugin.attributes = kAttributes;
  plugin.nstate = lattice_nstate;
  plugin.init = lattice_init;
  plugin.reset = lattice_reset;
  plugin.compute = lattice_compute;
  mjp_registerPlugin(&plugin);
}

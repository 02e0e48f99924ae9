// The crawler's lattice force as a MuJoCo passive-force engine plugin ("crawler.lattice").
//
// Computes, at every mj_passive, what the compiled mjcb_passive (crawler/robot/callback.py)
// adds to qfrc_passive, for a fitted bspline3 force law (fe_surrogate/law/kernel.py):
//
//   r = r0 + A q,  rdot = A qdot                         (crawler/robot/coupling.py)
//   f = -E A^T grad w(r) - A^T (c_bar + C_hyst(r)) rdot
//
// w is the law's cubic B-spline with its outside extension and occupancy test, minus an
// optional linear shear tilt beta gamma (the global gait's shear bias); C_hyst is the
// hysteretic (loss-factor) damping from the forward-difference Hessian of w. The energy
// ledger the callback books into mjData.userdata is NOT computed here.
//
// Everything the plugin needs is carried by the model: the custom numeric named by the
// instance's config attribute "numeric" (default "crawler_lattice") holds, as doubles,
//
//   [0] layout version (1)   [1] nv
//   [2..4] coefficient grid N0 N1 N2      [5..7] occupancy grid n0 n1 n2
//   [8..10] origin   [11..13] 1/spacing   [14..16] intervals   [17..19] lo   [20..22] hi
//   [23..25] outside stiffness   [26..28] saturation lengths
//   [29] E (J)   [30..32] r0   [33..35] c_bar (N s m)   [36..38] modal masses (kg)
//   [39..41] scales s (m)   [42] loss factor   [43] shear tilt beta
//   [44 .. 44+3nv) A, row-major (3, nv), 1/m
//   then the coefficients (N0 N1 N2, C order), then the occupancy (n0 n1 n2, 0 or 1).
//
// Written by crawler/robot/plugin/model.py. No plugin state, no per-data memory: the numeric
// is looked up by name at each call (models carry a handful of numerics).

#include <math.h>
#include <stdio.h>
#include <string.h>

#include <mujoco/mujoco.h>

#define LAYOUT_VERSION 1
#define HEADER 44
#define CURVATURE_STEP 1e-6  // forward-difference step of the gradient in r (coupling.py)
#define DEFAULT_NUMERIC "crawler_lattice"

static const char* kAttributes[] = {"numeric"};

typedef struct {
  const mjtNum* h;      // header
  const mjtNum* a;      // jacobian (3, nv)
  const mjtNum* coef;   // (N0, N1, N2)
  const mjtNum* occ;    // (n0, n1, n2)
  int n1, n2;           // coefficient grid strides
  int o0, o1, o2;       // occupancy grid
  int nv;
} Law;

// ---------------------------------------------------------------- the force law (kernel.py)

static int span(double x, double origin, double inv_h, int n_int, double b0[4], double b1[4]) {
  double u = (x - origin) * inv_h;
  double fi = floor(u);
  long i = (long)fi;
  if (i < 0) i = 0;
  else if (i > n_int - 1) i = n_int - 1;
  double t = u - (double)i;
  double s = 1.0 - t;
  double t2 = t * t;
  b0[0] = s * s * s / 6.0;
  b0[1] = (3.0 * t2 * t - 6.0 * t2 + 4.0) / 6.0;
  b0[2] = (-3.0 * t2 * t + 3.0 * t2 + 3.0 * t + 1.0) / 6.0;
  b0[3] = t2 * t / 6.0;
  b1[0] = -0.5 * s * s * inv_h;
  b1[1] = (1.5 * t2 - 2.0 * t) * inv_h;
  b1[2] = (-1.5 * t2 + t + 0.5) * inv_h;
  b1[3] = 0.5 * t2 * inv_h;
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

// w and its gradient at x into out[0..3] (with the shear tilt); returns 1 outside the domain.
static int evaluate(const Law* law, const double x[3], double out[4]) {
  const mjtNum* h = law->h;
  const mjtNum *origin = h + 8, *inv_h = h + 11, *n_int = h + 14, *lo = h + 17, *hi = h + 20;
  const mjtNum *stiffness = h + 23, *saturation = h + 26;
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

  double table[3][2][4];
  int start[3];
  for (int a = 0; a < 3; a++) {
    start[a] = span(p[a], origin[a], inv_h[a], (int)n_int[a], table[a][0], table[a][1]);
  }
  double t12[4][2][2] = {{{0}}};
  for (int i = 0; i < 4; i++) {
    for (int j = 0; j < 4; j++) {
      const mjtNum* row = law->coef + ((start[0] + i) * law->n1 + start[1] + j) * law->n2 + start[2];
      double c0 = 0.0, c1 = 0.0;
      for (int k = 0; k < 4; k++) {
        c0 += row[k] * table[2][0][k];
        c1 += row[k] * table[2][1][k];
      }
      for (int ob = 0; ob < 2; ob++) {
        t12[i][ob][0] += table[1][ob][j] * c0;
        t12[i][ob][1] += table[1][ob][j] * c1;
      }
    }
  }
  double jet[2][2][2] = {{{0}}};
  for (int oa = 0; oa < 2; oa++)
    for (int i = 0; i < 4; i++)
      for (int ob = 0; ob < 2; ob++)
        for (int oc = 0; oc < 2; oc++) jet[oa][ob][oc] += table[0][oa][i] * t12[i][ob][oc];

  if (in_box) {
    out[0] = jet[0][0][0];
    out[1] = jet[1][0][0];
    out[2] = jet[0][1][0];
    out[3] = jet[0][0][1];
  } else {  // outside extension (force_law.py): saturated multilinear continuation + springs
    double phi[3], dphi[3], spring[3], energy = 0.0;
    for (int a = 0; a < 3; a++) {
      double y = d[a] / saturation[a];
      double th = tanh(y);
      phi[a] = saturation[a] * th;
      dphi[a] = 1.0 - th * th;
      energy += stiffness[a] * (saturation[a] * saturation[a]) * spring_profile(y);
      spring[a] = stiffness[a] * (d[a] - phi[a]);
    }
    double w = 0.0, g0 = 0.0, g1 = 0.0, g2 = 0.0;
    for (int oa = 0; oa < 2; oa++)
      for (int ob = 0; ob < 2; ob++)
        for (int oc = 0; oc < 2; oc++) {
          double jv = jet[oa][ob][oc];
          double f0 = oa ? phi[0] : 1.0, f1 = ob ? phi[1] : 1.0, f2 = oc ? phi[2] : 1.0;
          w += jv * f0 * f1 * f2;
          if (oa) g0 += jv * f1 * f2;
          if (ob) g1 += jv * f0 * f2;
          if (oc) g2 += jv * f0 * f1;
        }
    out[0] = w + energy;
    out[1] = g0 * dphi[0] + spring[0];
    out[2] = g1 * dphi[1] + spring[1];
    out[3] = g2 * dphi[2] + spring[2];
  }
  double beta = h[43];
  if (beta != 0.0) {  // the shear tilt -beta gamma (crawler/robot/scene.py shear_biased)
    out[0] -= beta * x[1];
    out[2] -= beta;
  }
  return outside;
}

// ------------------------------------------------ hysteretic damping (coupling.py)

// Eigen-decomposition of a symmetric n x n matrix (n <= 3) by cyclic Jacobi rotations:
// a is overwritten (its diagonal holds the eigenvalues), v receives the eigenvectors (columns).
static void jacobi_eigen(int n, double a[3][3], double v[3][3]) {
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++) v[i][j] = (i == j) ? 1.0 : 0.0;
  for (int sweep = 0; sweep < 64; sweep++) {
    double off = 0.0, diag = 0.0;
    for (int i = 0; i < n; i++) {
      diag += a[i][i] * a[i][i];
      for (int j = i + 1; j < n; j++) off += a[i][j] * a[i][j];
    }
    if (off <= 1e-36 * diag || off == 0.0) return;
    for (int p = 0; p < n; p++)
      for (int q = p + 1; q < n; q++) {
        if (a[p][q] == 0.0) continue;
        double theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
        double t = (theta >= 0.0 ? 1.0 : -1.0) / (fabs(theta) + sqrt(theta * theta + 1.0));
        double c = 1.0 / sqrt(t * t + 1.0), s = t * c;
        for (int k = 0; k < n; k++) {  // a <- a J
          double akp = a[k][p], akq = a[k][q];
          a[k][p] = c * akp - s * akq;
          a[k][q] = s * akp + c * akq;
        }
        for (int k = 0; k < n; k++) {  // a <- J^T a
          double apk = a[p][k], aqk = a[q][k];
          a[p][k] = c * apk - s * aqk;
          a[q][k] = s * apk + c * aqk;
        }
        for (int k = 0; k < n; k++) {  // v <- v J
          double vkp = v[k][p], vkq = v[k][q];
          v[k][p] = c * vkp - s * vkq;
          v[k][q] = s * vkp + c * vkq;
        }
      }
  }
}

// c_bar (3 x 3, N s m) of the loss-factor damping over the coordinates with mass > 0.
static void hysteretic_damping(const double hess[3][3], const mjtNum mass[3], const mjtNum scales[3],
                               double energy_scale, double loss_factor, double out[3][3]) {
  int idx[3], n = 0;
  for (int i = 0; i < 3; i++) {
    if (mass[i] > 0.0) idx[n++] = i;
    for (int j = 0; j < 3; j++) out[i][j] = 0.0;
  }
  if (n == 0) return;
  double a[3][3] = {{0}}, v[3][3];
  for (int p = 0; p < n; p++)
    for (int q = 0; q < n; q++) {
      int i = idx[p], j = idx[q];
      double w = 0.5 * (hess[i][j] + hess[j][i]);
      a[p][q] = energy_scale * w / (scales[i] * scales[j] * sqrt(mass[i] * mass[j]));
    }
  jacobi_eigen(n, a, v);
  for (int p = 0; p < n; p++)
    for (int q = 0; q < n; q++) {
      double root = 0.0;
      for (int k = 0; k < n; k++) root += v[p][k] * sqrt(fabs(a[k][k])) * v[q][k];
      int i = idx[p], j = idx[q];
      out[i][j] = loss_factor * sqrt(mass[i] * mass[j]) * root * scales[i] * scales[j];
    }
}

// ---------------------------------------------------------------- the plugin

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
  if (size < HEADER || (int)h[0] != LAYOUT_VERSION || (int)h[1] != m->nv) {
    snprintf(error, error_sz, "crawler.lattice: numeric '%s' is not a layout-%d law for nv=%d",
             name, LAYOUT_VERSION, (int)m->nv);
    return 0;
  }
  int nv = (int)h[1], n0 = (int)h[2], n1 = (int)h[3], n2 = (int)h[4];
  int o0 = (int)h[5], o1 = (int)h[6], o2 = (int)h[7];
  if (size != HEADER + 3 * nv + n0 * n1 * n2 + o0 * o1 * o2) {
    snprintf(error, error_sz, "crawler.lattice: numeric '%s' has %d values, its header says %d",
             name, size, HEADER + 3 * nv + n0 * n1 * n2 + o0 * o1 * o2);
    return 0;
  }
  for (int a = 0; a < 3; a++) {
    if ((int)h[14 + a] + 3 != (int)h[2 + a]) {
      snprintf(error, error_sz, "crawler.lattice: numeric '%s': %d intervals need %d coefficients on axis %d",
               name, (int)h[14 + a], (int)h[14 + a] + 3, a);
      return 0;
    }
  }
  law->h = h;
  law->a = h + HEADER;
  law->coef = law->a + 3 * nv;
  law->occ = law->coef + n0 * n1 * n2;
  law->n1 = n1;
  law->n2 = n2;
  law->o0 = o0;
  law->o1 = o1;
  law->o2 = o2;
  law->nv = nv;
  return 1;
}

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

// The lattice's generalized force at (qpos, qvel), added to `qfrc` (callback.py, make_core).
static void lattice_force(const Law* law, const mjtNum* qpos, const mjtNum* qvel, mjtNum* qfrc) {
  const mjtNum* h = law->h;
  const mjtNum* A = law->a;
  int nv = law->nv;
  double r[3] = {h[30], h[31], h[32]}, v[3] = {0.0, 0.0, 0.0};
  for (int j = 0; j < nv; j++) {
    double a0 = A[j], a1 = A[nv + j], a2 = A[2 * nv + j];
    r[0] += a0 * qpos[j];
    r[1] += a1 * qpos[j];
    r[2] += a2 * qpos[j];
    v[0] += a0 * qvel[j];
    v[1] += a1 * qvel[j];
    v[2] += a2 * qvel[j];
  }
  double out[4] = {0.0, 0.0, 0.0, 0.0};
  int finite = isfinite(r[0]) && isfinite(r[1]) && isfinite(r[2]);
  if (finite) {
    evaluate(law, r, out);
    finite = isfinite(out[0]) && isfinite(out[1]) && isfinite(out[2]) && isfinite(out[3]);
  }
  double e = h[29];
  const mjtNum *damping = h + 33, *mm = h + 36;
  double d0 = damping[0] * v[0], d1 = damping[1] * v[1], d2 = damping[2] * v[2];
  if (finite && ((mm[0] > 0.0 && v[0] != 0.0) || (mm[1] > 0.0 && v[1] != 0.0) || (mm[2] > 0.0 && v[2] != 0.0))) {
    double hess[3][3] = {{0}}, cb[3][3], probe[4];
    for (int j = 0; j < 3; j++) {
      if (mm[j] > 0.0) {
        double x[3] = {r[0] + CURVATURE_STEP * (j == 0), r[1] + CURVATURE_STEP * (j == 1),
                       r[2] + CURVATURE_STEP * (j == 2)};
        evaluate(law, x, probe);
        for (int i = 0; i < 3; i++) hess[i][j] = (probe[i + 1] - out[i + 1]) / CURVATURE_STEP;
      }
    }
    hysteretic_damping(hess, mm, h + 39, e, h[42], cb);
    d0 += cb[0][0] * v[0] + cb[0][1] * v[1] + cb[0][2] * v[2];
    d1 += cb[1][0] * v[0] + cb[1][1] * v[1] + cb[1][2] * v[2];
    d2 += cb[2][0] * v[0] + cb[2][1] * v[1] + cb[2][2] * v[2];
  }
  for (int j = 0; j < nv; j++) {
    double a0 = A[j], a1 = A[nv + j], a2 = A[2 * nv + j];
    double fel = finite ? -e * (a0 * out[1] + a1 * out[2] + a2 * out[3]) : 0.0;
    double fld = -(a0 * d0 + a1 * d1 + a2 * d2);
    qfrc[j] += fel + fld;
  }
}

static void lattice_compute(const mjModel* m, mjData* d, int instance, int capability_bit) {
  if (!(capability_bit & mjPLUGIN_PASSIVE)) return;
  Law law;
  char error[256];
  if (!resolve(m, instance, &law, error, sizeof(error))) {
    mju_error("%s", error);
    return;
  }
  lattice_force(&law, d->qpos, d->qvel, d->qfrc_passive);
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

// Copyright 2025 ik_service developers
//
// Licensed under the Apache License, Version 2.0 (the "License");
// you may not use this file except in compliance with the License.
// You may obtain a copy of the License at
//
//     http://www.apache.org/licenses/LICENSE-2.0
//
// Unless required by applicable law or agreed to in writing, software
// distributed under the License is distributed on an "AS IS" BASIS,
// WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
// See the License for the specific language governing permissions and
// limitations under the License.

// ik_service.analytic._compiled: the compiled hot path of the three_parallel family.
//
// A port of ThreeParallel.solve (ik_service/analytic/families.py), which stays the
// reference (test/test_analytic_compiled.py checks that both give the same candidates), and
// of the check of every candidate: a product-of-exponentials FK of the 6 joints and its
// position and orientation errors (closed_form.py's `_pose_errors`), and of the limits'
// expansion (ClosedForm._equivalents: every in-limit equivalent, nearest the seed first).
// Python builds the constants once (ThreeParallel.compiled_spec) and keeps the polishing
// and the results. Plain CPython API: floats and bytes in, tuples and bytes out, no numpy,
// no Pinocchio.

#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

namespace
{

constexpr double kRootTolerance = 1e-9;     // subproblems.ROOT_TOLERANCE
constexpr double kDegenerate = 1e-12;       // subproblems.DEGENERATE
constexpr double kPi = 3.14159265358979323846;
constexpr char kCapsule[] = "ik_service.analytic._compiled.ThreeParallel";

struct V3
{
  double x, y, z;
};

inline double dot(const V3 & a, const V3 & b) {return a.x * b.x + a.y * b.y + a.z * b.z;}
inline V3 cross(const V3 & a, const V3 & b)
{
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}

// rot(k, theta) p by Rodrigues' formula
inline V3 rotate(const V3 & k, double theta, const V3 & p)
{
  const double c = std::cos(theta), s = std::sin(theta);
  const double along = dot(k, p) * (1.0 - c);
  const V3 kp = cross(k, p);
  return {c * p.x + s * kp.x + along * k.x, c * p.y + s * kp.y + along * k.y,
    c * p.z + s * kp.z + along * k.z};
}

inline V3 turned(double along, const V3 & axis, double c, const V3 & normal, double s,
  const V3 & side)
{
  return {along * axis.x + c * normal.x + s * side.x, along * axis.y + c * normal.y + s * side.y,
    along * axis.z + c * normal.z + s * side.z};
}

struct Root
{
  double angle;
  int sign;
};

// a cos(theta) + b sin(theta) = c: returns the number of roots (-1: a = b = 0)
int cosine_roots(double a, double b, double c, Root * roots)
{
  const double r = std::hypot(a, b);
  if (r < kDegenerate) {
    return -1;
  }
  const double x = c / r;
  const double phi = std::atan2(b, a);
  if (x > 1.0 || x < -1.0) {
    if (std::fabs(x) > 1.0 + kRootTolerance) {
      return 0;
    }
    roots[0] = {x > 0 ? phi : phi + kPi, 0};
    return 1;
  }
  const double delta = std::acos(x);
  if (delta == 0.0 || delta == kPi) {
    roots[0] = {phi + delta, 0};
    return 1;
  }
  roots[0] = {phi + delta, 1};
  roots[1] = {phi - delta, -1};
  return 2;
}

// theta wrapped into (-pi, pi], as subproblems.wrap
double wrap(double theta)
{
  theta = std::fmod(theta, 2.0 * kPi);
  if (theta > kPi) {
    return theta - 2.0 * kPi;
  }
  if (theta <= -kPi) {
    return theta + 2.0 * kPi;
  }
  return theta;
}

// The roots of a subproblem, or the free angle (singular) when it had none to choose.
int roots_or_free(int count, Root * roots, double free, bool * singular)
{
  if (count < 0) {
    roots[0] = {free, 0};
    *singular = true;
    return 1;
  }
  *singular = false;
  return count;
}

struct Candidate
{
  double theta[6];
  int signs[3];
  bool singular;
  double position_error, orientation_error;
};

struct Rigid
{
  double r[3][3];
  double t[3];
};

struct ThreeParallel
{
  V3 w0, w4, w5, u, v, q, p0;
  double sign2, sign3;
  double omega_along0;
  V3 omega_normal0, w0_x_omega;
  double height, p0_u, p0_v, cos4, sin4, const4, omega_along4;
  V3 omega_normal4, w4_x_omega;
  double p1_2d[2], upper[2], lower[2], wrist_2d[2];
  double elbow_cos, elbow_sin, elbow_const;
  Rigid home_inverse, home;
  V3 axes[6], points[6];
  double low[6], high[6];   // joint limits [rad]; +-inf for continuous joints

  void solve(const Rigid & e, const double hint[6], std::vector<Candidate> & out) const;
  void check(const Rigid & target, Candidate & candidate) const;
};

inline V3 apply(const double r[3][3], const V3 & v)
{
  return {r[0][0] * v.x + r[0][1] * v.y + r[0][2] * v.z,
    r[1][0] * v.x + r[1][1] * v.y + r[1][2] * v.z,
    r[2][0] * v.x + r[2][1] * v.y + r[2][2] * v.z};
}

inline V3 apply_transposed(const double r[3][3], const V3 & v)
{
  return {r[0][0] * v.x + r[1][0] * v.y + r[2][0] * v.z,
    r[0][1] * v.x + r[1][1] * v.y + r[2][1] * v.z,
    r[0][2] * v.x + r[1][2] * v.y + r[2][2] * v.z};
}

inline Rigid product(const Rigid & a, const Rigid & b)
{
  Rigid c;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      c.r[i][j] = a.r[i][0] * b.r[0][j] + a.r[i][1] * b.r[1][j] + a.r[i][2] * b.r[2][j];
    }
    c.t[i] = a.r[i][0] * b.t[0] + a.r[i][1] * b.t[1] + a.r[i][2] * b.t[2] + a.t[i];
  }
  return c;
}

void ThreeParallel::solve(const Rigid & e, const double hint[6],
  std::vector<Candidate> & out) const
{
  const V3 y = apply(e.r, q);
  const V3 arm = {y.x + e.t[0] - p0.x, y.y + e.t[1] - p0.y, y.z + e.t[2] - p0.z};
  Root roots0[2];
  bool free0;
  const int n0 = roots_or_free(
    cosine_roots(dot(arm, omega_normal0), dot(arm, w0_x_omega),
    height - omega_along0 * dot(arm, w0), roots0), roots0, hint[0], &free0);
  for (int i0 = 0; i0 < n0; ++i0) {
    const double theta0 = roots0[i0].angle;
    const double c0 = std::cos(theta0), s0 = std::sin(theta0);
    const V3 a = turned(omega_along0, w0, c0, omega_normal0, s0, w0_x_omega);
    const V3 g = apply_transposed(e.r, a);
    const V3 turned_u = rotate(w0, theta0, u), turned_v = rotate(w0, theta0, v);
    const double z_u = dot(arm, turned_u) + p0_u - p1_2d[0];
    const double z_v = dot(arm, turned_v) + p0_v - p1_2d[1];
    const double g5 = dot(g, w5);
    Root roots4[2];
    bool free4;
    const int n4 = roots_or_free(cosine_roots(cos4, sin4, g5 - const4, roots4), roots4,
        hint[4], &free4);
    for (int i4 = 0; i4 < n4; ++i4) {
      const double theta4 = roots4[i4].angle;
      const double c4 = std::cos(theta4), s4 = std::sin(theta4);
      const V3 h = turned(omega_along4, w4, c4, omega_normal4, -s4, w4_x_omega);
      const bool free5 = 1.0 - g5 * g5 < 1e-24;
      const double theta5 = free5 ? hint[5] :
        std::atan2(dot(w5, cross(g, h)), dot(g, h) - g5 * dot(w5, h));
      const V3 ev = apply(e.r, rotate(w5, -theta5, rotate(w4, -theta4, u)));
      const double total = std::atan2(dot(ev, turned_v), dot(ev, turned_u));
      const double ct = std::cos(total), st = std::sin(total);
      const double tx = z_u - (ct * wrist_2d[0] - st * wrist_2d[1]);
      const double ty = z_v - (st * wrist_2d[0] + ct * wrist_2d[1]);
      Root roots2[2];
      bool free2;
      const int n2 = roots_or_free(
        cosine_roots(elbow_cos, elbow_sin, 0.5 * (tx * tx + ty * ty) - elbow_const, roots2),
        roots2, sign2 * hint[2], &free2);
      for (int i2 = 0; i2 < n2; ++i2) {
        const double phi = roots2[i2].angle;
        const double c2 = std::cos(phi), s2 = std::sin(phi);
        const double ex = c2 * upper[0] - s2 * upper[1] + lower[0];
        const double ey = s2 * upper[0] + c2 * upper[1] + lower[1];
        const bool free1 = ex * ex + ey * ey < 1e-24;
        const double theta1 = free1 ? hint[1] : std::atan2(ty, tx) - std::atan2(ey, ex);
        Candidate candidate;
        candidate.theta[0] = theta0;
        candidate.theta[1] = theta1;
        candidate.theta[2] = sign2 * phi;
        candidate.theta[3] = sign3 * (total - theta1 - phi);
        candidate.theta[4] = theta4;
        candidate.theta[5] = theta5;
        candidate.signs[0] = roots0[i0].sign;
        candidate.signs[1] = roots2[i2].sign;
        candidate.signs[2] = roots4[i4].sign;
        candidate.singular = free0 || free4 || free5 || free2 || free1 ||
          roots0[i0].sign == 0 || roots2[i2].sign == 0 || roots4[i4].sign == 0;
        out.push_back(candidate);
      }
    }
  }
}

// The FK of the 6 joints (product of exponentials) and its errors to the target.
void ThreeParallel::check(const Rigid & target, Candidate & candidate) const
{
  Rigid pose = {{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}, {0, 0, 0}};
  for (int j = 0; j < 6; ++j) {
    const V3 & k = axes[j];
    const V3 & p = points[j];
    const double c = std::cos(candidate.theta[j]), s = std::sin(candidate.theta[j]);
    const double w = 1.0 - c;
    Rigid joint;
    joint.r[0][0] = c + w * k.x * k.x;
    joint.r[1][1] = c + w * k.y * k.y;
    joint.r[2][2] = c + w * k.z * k.z;
    joint.r[0][1] = w * k.x * k.y - s * k.z;
    joint.r[1][0] = w * k.x * k.y + s * k.z;
    joint.r[0][2] = w * k.x * k.z + s * k.y;
    joint.r[2][0] = w * k.x * k.z - s * k.y;
    joint.r[1][2] = w * k.y * k.z - s * k.x;
    joint.r[2][1] = w * k.y * k.z + s * k.x;
    const V3 moved = apply(joint.r, p);
    joint.t[0] = p.x - moved.x;
    joint.t[1] = p.y - moved.y;
    joint.t[2] = p.z - moved.z;
    pose = product(pose, joint);
  }
  pose = product(pose, home);
  const double dx = pose.t[0] - target.t[0], dy = pose.t[1] - target.t[1];
  const double dz = pose.t[2] - target.t[2];
  candidate.position_error = std::sqrt(dx * dx + dy * dy + dz * dz);
  double d[3][3];  // R R_t^T
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      d[i][j] = pose.r[i][0] * target.r[j][0] + pose.r[i][1] * target.r[j][1] +
        pose.r[i][2] * target.r[j][2];
    }
  }
  const double sx = d[2][1] - d[1][2], sy = d[0][2] - d[2][0], sz = d[1][0] - d[0][1];
  candidate.orientation_error = std::atan2(0.5 * std::sqrt(sx * sx + sy * sy + sz * sz),
      0.5 * (d[0][0] + d[1][1] + d[2][2] - 1.0));
}

// Read n floats from a Python sequence into out; false (with an exception set) otherwise.
bool read_floats(PyObject * sequence, double * out, Py_ssize_t n, const char * what)
{
  PyObject * fast = PySequence_Fast(sequence, what);
  if (fast == nullptr) {
    return false;
  }
  if (PySequence_Fast_GET_SIZE(fast) != n) {
    PyErr_Format(PyExc_ValueError, "%s: %zd values expected, got %zd", what, n,
      PySequence_Fast_GET_SIZE(fast));
    Py_DECREF(fast);
    return false;
  }
  PyObject ** items = PySequence_Fast_ITEMS(fast);
  for (Py_ssize_t i = 0; i < n; ++i) {
    out[i] = PyFloat_AsDouble(items[i]);
    if (out[i] == -1.0 && PyErr_Occurred()) {
      Py_DECREF(fast);
      return false;
    }
  }
  Py_DECREF(fast);
  return true;
}

// A pose given as 3 or 4 rows of 4 floats (nested lists).
bool read_rigid(PyObject * rows, Rigid & pose)
{
  PyObject * fast = PySequence_Fast(rows, "the pose must be rows of 4 floats");
  if (fast == nullptr) {
    return false;
  }
  if (PySequence_Fast_GET_SIZE(fast) < 3) {
    Py_DECREF(fast);
    PyErr_SetString(PyExc_ValueError, "the pose must have at least 3 rows");
    return false;
  }
  for (int i = 0; i < 3; ++i) {
    double row[4];
    if (!read_floats(PySequence_Fast_GET_ITEM(fast, i), row, 4, "a pose row")) {
      Py_DECREF(fast);
      return false;
    }
    pose.r[i][0] = row[0];
    pose.r[i][1] = row[1];
    pose.r[i][2] = row[2];
    pose.t[i] = row[3];
  }
  Py_DECREF(fast);
  return true;
}

void destroy(PyObject * capsule)
{
  delete static_cast<ThreeParallel *>(PyCapsule_GetPointer(capsule, kCapsule));
}

V3 v3(const double * values) {return {values[0], values[1], values[2]};}

// Read the attribute `name` of spec into out: n floats (a sequence), or one (n = 0: a
// number). False with an exception set otherwise.
bool read_field(PyObject * spec, const char * name, double * out, Py_ssize_t n = 0)
{
  PyObject * value = PyObject_GetAttrString(spec, name);
  if (value == nullptr) {
    return false;
  }
  bool ok;
  if (n == 0) {
    *out = PyFloat_AsDouble(value);
    ok = !(*out == -1.0 && PyErr_Occurred());
  } else {
    ok = read_floats(value, out, n, name);
  }
  Py_DECREF(value);
  return ok;
}

bool read_field(PyObject * spec, const char * name, V3 & out)
{
  double values[3];
  if (!read_field(spec, name, values, 3)) {
    return false;
  }
  out = v3(values);
  return true;
}

bool read_field(PyObject * spec, const char * name, Rigid & pose)
{
  double values[12];  // 3 rows of 4
  if (!read_field(spec, name, values, 12)) {
    return false;
  }
  for (int i = 0; i < 3; ++i) {
    pose.r[i][0] = values[4 * i];
    pose.r[i][1] = values[4 * i + 1];
    pose.r[i][2] = values[4 * i + 2];
    pose.t[i] = values[4 * i + 3];
  }
  return true;
}

// ThreeParallel from a ThreeParallelSpec (ik_service/analytic/families.py), field by field
// (the struct's members have the spec's names); false with an exception set otherwise.
bool read_spec(PyObject * spec, ThreeParallel & f)
{
  double axes[18], points[18];
  bool ok = read_field(spec, "w0", f.w0) && read_field(spec, "w4", f.w4) &&
    read_field(spec, "w5", f.w5) && read_field(spec, "u", f.u) &&
    read_field(spec, "v", f.v) && read_field(spec, "q", f.q) &&
    read_field(spec, "p0", f.p0) && read_field(spec, "sign2", &f.sign2) &&
    read_field(spec, "sign3", &f.sign3) && read_field(spec, "omega_along0", &f.omega_along0) &&
    read_field(spec, "omega_normal0", f.omega_normal0) &&
    read_field(spec, "w0_x_omega", f.w0_x_omega) && read_field(spec, "height", &f.height) &&
    read_field(spec, "p0_u", &f.p0_u) && read_field(spec, "p0_v", &f.p0_v) &&
    read_field(spec, "cos4", &f.cos4) && read_field(spec, "sin4", &f.sin4) &&
    read_field(spec, "const4", &f.const4) && read_field(spec, "omega_along4", &f.omega_along4) &&
    read_field(spec, "omega_normal4", f.omega_normal4) &&
    read_field(spec, "w4_x_omega", f.w4_x_omega) && read_field(spec, "p1_2d", f.p1_2d, 2) &&
    read_field(spec, "upper", f.upper, 2) && read_field(spec, "lower", f.lower, 2) &&
    read_field(spec, "wrist_2d", f.wrist_2d, 2) && read_field(spec, "elbow_cos", &f.elbow_cos) &&
    read_field(spec, "elbow_sin", &f.elbow_sin) &&
    read_field(spec, "elbow_const", &f.elbow_const) &&
    read_field(spec, "home_inverse", f.home_inverse) && read_field(spec, "home", f.home) &&
    read_field(spec, "axes", axes, 18) && read_field(spec, "points", points, 18) &&
    read_field(spec, "low", f.low, 6) && read_field(spec, "high", f.high, 6);
  if (ok) {
    for (int j = 0; j < 6; ++j) {
      f.axes[j] = v3(axes + 3 * j);
      f.points[j] = v3(points + 3 * j);
    }
  }
  return ok;
}

// three_parallel(spec) -> capsule, spec a ThreeParallelSpec.
PyObject * make(PyObject *, PyObject * args)
{
  PyObject * spec;
  if (!PyArg_ParseTuple(args, "O", &spec)) {
    return nullptr;
  }
  auto * family = new ThreeParallel();
  if (!read_spec(spec, *family)) {
    delete family;
    return nullptr;
  }
  PyObject * capsule = PyCapsule_New(family, kCapsule, destroy);
  if (capsule == nullptr) {
    delete family;
  }
  return capsule;
}

// The rank of a branch: its index in itertools.product((1, 0, -1), repeat=3), the order of
// closed_form.BRANCHES (shoulder, elbow, wrist; + before 0 before -).
int rank(const Candidate & candidate)
{
  int value = 0;
  for (int sign : candidate.signs) {
    value = 3 * value + (sign > 0 ? 0 : (sign == 0 ? 1 : 2));
  }
  return value;
}

// ((theta (6,)), branch rank, singular, position_error, orientation_error)
PyObject * as_tuple(const Candidate & candidate, const double t[6])
{
  return Py_BuildValue(
    "(dddddd)iOdd", t[0], t[1], t[2], t[3], t[4], t[5], rank(candidate),
    candidate.singular ? Py_True : Py_False, candidate.position_error,
    candidate.orientation_error);
}

// The common part of `candidates` and `ranked`: parse (capsule, target_rows, hint) and
// solve; hint (the seed) is copied to `hint_out` when given. False with an exception set.
bool solve_call(PyObject * args, const ThreeParallel ** family, Rigid * target,
  std::vector<Candidate> & found, double * hint_out = nullptr)
{
  PyObject * capsule, * rows, * hint_sequence;
  if (!PyArg_ParseTuple(args, "OOO", &capsule, &rows, &hint_sequence)) {
    return false;
  }
  *family = static_cast<const ThreeParallel *>(PyCapsule_GetPointer(capsule, kCapsule));
  double hint[6];
  if (*family == nullptr || !read_rigid(rows, *target) ||
    !read_floats(hint_sequence, hint, 6, "the hint"))
  {
    return false;
  }
  found.reserve(8);
  (*family)->solve(product(*target, (*family)->home_inverse), hint, found);
  if (hint_out != nullptr) {
    std::copy(hint, hint + 6, hint_out);
  }
  return true;
}

// candidates(capsule, target_rows, hint) -> (thetas, meta, worst): thetas the k x 6 angles as
// bytes of float64 (row-major, wrapped into (-pi, pi]), meta one (branch rank, singular,
// position_error, orientation_error) per row, in branch order, errors of the FK above;
// worst the largest of those errors (0 for none).
PyObject * candidates(PyObject *, PyObject * args)
{
  const ThreeParallel * family;
  Rigid target;
  std::vector<Candidate> found;
  if (!solve_call(args, &family, &target, found)) {
    return nullptr;
  }
  std::stable_sort(found.begin(), found.end(),
    [](const Candidate & a, const Candidate & b) {return rank(a) < rank(b);});
  std::vector<double> thetas(6 * found.size());
  double worst = 0.0;
  PyObject * meta = PyTuple_New(static_cast<Py_ssize_t>(found.size()));
  if (meta == nullptr) {
    return nullptr;
  }
  for (std::size_t i = 0; i < found.size(); ++i) {
    Candidate & candidate = found[i];
    family->check(target, candidate);
    for (int j = 0; j < 6; ++j) {
      thetas[6 * i + j] = wrap(candidate.theta[j]);
    }
    worst = std::max({worst, candidate.position_error, candidate.orientation_error});
    PyObject * item = Py_BuildValue(
      "iOdd", rank(candidate), candidate.singular ? Py_True : Py_False,
      candidate.position_error, candidate.orientation_error);
    if (item == nullptr) {
      Py_DECREF(meta);
      return nullptr;
    }
    PyTuple_SET_ITEM(meta, static_cast<Py_ssize_t>(i), item);
  }
  PyObject * bytes = PyBytes_FromStringAndSize(
    reinterpret_cast<const char *>(thetas.data()),
    static_cast<Py_ssize_t>(thetas.size() * sizeof(double)));
  if (bytes == nullptr) {
    Py_DECREF(meta);
    return nullptr;
  }
  return Py_BuildValue("NNd", bytes, meta, worst);
}

// The in-limit equivalents of one joint's angle: angle + 2 pi n for n in [first, last];
// closed_form.turns_within's rule (a ratio's rounding corrected both ways, in its order).
void turns_within(double angle, double low, double high, double * first, double * last)
{
  const double turn = 2.0 * kPi;
  double n = std::ceil((low - angle) / turn);
  n -= (angle + turn * (n - 1.0) >= low) ? 1.0 : 0.0;
  n += (angle + turn * n < low) ? 1.0 : 0.0;
  double m = std::floor((high - angle) / turn);
  m += (angle + turn * (m + 1.0) <= high) ? 1.0 : 0.0;
  m -= (angle + turn * m > high) ? 1.0 : 0.0;
  *first = n;
  *last = m;
}

// The equivalent of angle (mod 2 pi) within [low, high] nearest seed (ClosedForm._nearest:
// the first of the nearest, by `turns_within`); false if none.
bool nearest_in_limits(double angle, double seed, double low, double high, double * out)
{
  const double near = seed + wrap(angle - seed);
  if (low <= near && near <= high) {
    *out = near;
    return true;
  }
  double first, last;
  turns_within(near, low, high, &first, &last);
  bool found = false;
  double best = 0.0;
  for (double n = first; n <= last; n += 1.0) {
    const double value = near + 2.0 * kPi * n;
    if (!found || std::fabs(value - seed) < std::fabs(best - seed)) {
      best = value;
      found = true;
    }
  }
  *out = best;
  return found;
}

// ranked(capsule, target_rows, seed) -> the candidates as `candidates` gives them, each at
// its in-limit equivalent nearest the seed (those with none dropped), nearest first.
PyObject * ranked(PyObject *, PyObject * args)
{
  const ThreeParallel * family;
  Rigid target;
  std::vector<Candidate> found;
  double seed[6];
  if (!solve_call(args, &family, &target, found, seed)) {
    return nullptr;
  }
  std::vector<std::pair<double, std::size_t>> order;
  for (std::size_t i = 0; i < found.size(); ++i) {
    Candidate & candidate = found[i];
    double distance = 0.0;
    bool inside = true;
    for (int j = 0; j < 6 && inside; ++j) {
      inside = nearest_in_limits(candidate.theta[j], seed[j], family->low[j], family->high[j],
          &candidate.theta[j]);
      distance += (candidate.theta[j] - seed[j]) * (candidate.theta[j] - seed[j]);
    }
    if (inside) {
      order.emplace_back(distance, i);
    }
  }
  std::stable_sort(order.begin(), order.end(),
    [](const auto & a, const auto & b) {return a.first < b.first;});
  PyObject * result = PyTuple_New(static_cast<Py_ssize_t>(order.size()));
  if (result == nullptr) {
    return nullptr;
  }
  for (std::size_t i = 0; i < order.size(); ++i) {
    Candidate & candidate = found[order[i].second];
    family->check(target, candidate);
    const double * t = candidate.theta;
    PyObject * item = as_tuple(candidate, t);
    if (item == nullptr) {
      Py_DECREF(result);
      return nullptr;
    }
    PyTuple_SET_ITEM(result, static_cast<Py_ssize_t>(i), item);
  }
  return result;
}

// equivalents(capsule, thetas, seed) -> (rows, origin): the compiled
// ClosedForm._equivalents. thetas: k x 6 float64 bytes; seed: 6 floats or None. Every
// in-limit equivalent of each row (a continuous joint's nearest the seed, or 0), per row in
// itertools.product order (first joint slowest), then nearest the seed first (stable, by the
// squared distance) when a seed is given. rows: float64 bytes (n x 6); origin: int64 bytes,
// the row of thetas each came from.
PyObject * equivalents(PyObject *, PyObject * args)
{
  PyObject * capsule, * seed_sequence;
  Py_buffer thetas;
  if (!PyArg_ParseTuple(args, "Oy*O", &capsule, &thetas, &seed_sequence)) {
    return nullptr;
  }
  const auto * family =
    static_cast<const ThreeParallel *>(PyCapsule_GetPointer(capsule, kCapsule));
  double seed[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  const bool seeded = seed_sequence != Py_None;
  if (family == nullptr || thetas.len % (6 * sizeof(double)) != 0 ||
    (seeded && !read_floats(seed_sequence, seed, 6, "the seed")))
  {
    if (!PyErr_Occurred()) {
      PyErr_SetString(PyExc_ValueError, "thetas: k x 6 float64 bytes expected");
    }
    PyBuffer_Release(&thetas);
    return nullptr;
  }
  const std::size_t k = static_cast<std::size_t>(thetas.len) / (6 * sizeof(double));
  std::vector<double> source(6 * k);
  std::memcpy(source.data(), thetas.buf, source.size() * sizeof(double));
  PyBuffer_Release(&thetas);
  std::vector<double> rows;
  std::vector<std::int64_t> origin;
  for (std::size_t c = 0; c < k; ++c) {
    double value[6], first[6];
    int count[6];
    bool empty = false;
    for (int j = 0; j < 6; ++j) {
      value[j] = source[6 * c + j];
      first[j] = 0.0;
      count[j] = 1;
      if (!std::isfinite(family->low[j]) || !std::isfinite(family->high[j])) {
        value[j] = seed[j] + wrap(value[j] - seed[j]);
        continue;
      }
      double last;
      turns_within(value[j], family->low[j], family->high[j], &first[j], &last);
      count[j] = static_cast<int>(last - first[j] + 1.0);
      empty = empty || count[j] <= 0;
    }
    if (empty) {
      continue;
    }
    int offset[6] = {0, 0, 0, 0, 0, 0};
    while (true) {
      for (int j = 0; j < 6; ++j) {
        rows.push_back(value[j] + 2.0 * kPi * (first[j] + offset[j]));
      }
      origin.push_back(static_cast<std::int64_t>(c));
      int j = 5;
      while (j >= 0 && ++offset[j] == count[j]) {
        offset[j--] = 0;
      }
      if (j < 0) {
        break;
      }
    }
  }
  const std::size_t n = origin.size();
  std::vector<std::size_t> order(n);
  for (std::size_t i = 0; i < n; ++i) {
    order[i] = i;
  }
  if (seeded) {
    std::vector<double> distance(n, 0.0);
    for (std::size_t i = 0; i < n; ++i) {
      for (int j = 0; j < 6; ++j) {
        const double d = rows[6 * i + j] - seed[j];
        distance[i] += d * d;
      }
    }
    std::stable_sort(order.begin(), order.end(),
      [&distance](std::size_t a, std::size_t b) {return distance[a] < distance[b];});
  }
  std::vector<double> sorted_rows(6 * n);
  std::vector<std::int64_t> sorted_origin(n);
  for (std::size_t i = 0; i < n; ++i) {
    std::copy(&rows[6 * order[i]], &rows[6 * order[i]] + 6, &sorted_rows[6 * i]);
    sorted_origin[i] = origin[order[i]];
  }
  // never a null pointer: "y#" makes None of one (no row is n == 0)
  static const char kNone[1] = {0};
  return Py_BuildValue("y#y#",
    n ? reinterpret_cast<const char *>(sorted_rows.data()) : kNone,
    static_cast<Py_ssize_t>(sorted_rows.size() * sizeof(double)),
    n ? reinterpret_cast<const char *>(sorted_origin.data()) : kNone,
    static_cast<Py_ssize_t>(sorted_origin.size() * sizeof(std::int64_t)));
}

PyMethodDef kMethods[] = {
  {"three_parallel", make, METH_VARARGS,
    "three_parallel(spec) -> capsule of a ThreeParallelSpec (ThreeParallel.compiled_spec())."},
  {"candidates", candidates, METH_VARARGS,
    "candidates(capsule, target_rows, hint) -> (k x 6 float64 bytes, ((branch rank, "
    "singular, position_error, orientation_error), ...), largest error), FK-checked."},
  {"ranked", ranked, METH_VARARGS,
    "ranked(capsule, target_rows, seed) -> the candidates at their in-limit equivalents "
    "nearest the seed, nearest first."},
  {"equivalents", equivalents, METH_VARARGS,
    "equivalents(capsule, k x 6 float64 bytes, seed or None) -> (n x 6 float64 bytes, n int64 "
    "bytes): every in-limit equivalent of each row, nearest the seed first."},
  {nullptr, nullptr, 0, nullptr}};

PyModuleDef kModule = {PyModuleDef_HEAD_INIT, "_compiled",
  "The compiled hot path of the three_parallel closed form (see src/analytic_compiled.cpp).", -1,
  kMethods, nullptr, nullptr, nullptr, nullptr};

}  // namespace

PyMODINIT_FUNC PyInit__compiled(void) {return PyModule_Create(&kModule);}

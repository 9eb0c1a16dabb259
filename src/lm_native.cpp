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

// ik_service.solvers._lm_native: the compiled search of levenberg_marquardt.
//
// A second implementation of the reference search, ik_service/solvers/search.py with the
// step of ik_service/solvers/levenberg_marquardt.py (no rest-posture pull), used through
// ik_service/solvers/compiled.py. What each part mirrors:
//   LMSearch(model, spec)       CompiledSearchSpec.of (compiled.py): every constant, read
//                               by field name from the spec; the model is copied
//   to_q                        RobotModel.to_pinocchio_q (core/model.py)
//   kinematics, evaluate        PinocchioBackend.solve_kinematics (core/pinocchio_backend.py)
//                               and Problem.evaluate (solvers/problem.py); the rotation
//                               error's log3 through its quaternion (equal to rounding)
//   converged                   Criterion.met (search.py)
//   normal_equations, propose   LevenbergMarquardt.propose (its Cholesky as L D L^T: no
//                               square roots; the same system)
//   accept                      LevenbergMarquardt.accept
//   attempt                     Search.attempt (LevenbergMarquardt.reset at its start;
//                               the clock read every kClockEvery trials)
//   unwrap                      Search.unwrap
//   verify                      result.verify, on PinocchioBackend.verification_poses' FK
//                               (a Data of its own, never the loop's)
//   keep_solution               Search.keep_solution
//   search, resume, run,        Search.run (the restart rows come from Python's
//   attempts_from, finish       RestartSequence); the answer is a SearchOutcome
//   search_many                 a job of CompiledSearch.search_many (compiled.py, run by
//                               solve_batch): Search.run for each target it takes from the
//                               TargetQueue its workers share, the GIL released throughout
// Arrays cross the boundary as C-contiguous float64 buffers; a search holds the GIL for its
// first millisecond (kGilHold) and releases it after that.

#include <Python.h>

#include <boost/python.hpp>

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/spatial.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>
#include <stdexcept>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

namespace bp = boost::python;

namespace
{

using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;
using RowMatrixXd = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Clock = std::chrono::steady_clock;

constexpr double kHold = 1e10;

// A read (or write) view of a C-contiguous float64 Python buffer of `size` doubles.
class Buffer
{
public:
  Buffer(const bp::object & object, Py_ssize_t size, bool writable, const char * name)
  {
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(object.ptr(), &view_, flags) != 0) {
      bp::throw_error_already_set();
    }
    if (view_.itemsize != 8 || view_.format == nullptr || std::string(view_.format) != "d" ||
      view_.len != size * 8)
    {
      PyBuffer_Release(&view_);
      throw std::invalid_argument(
              std::string(name) + " must be a C-contiguous float64 array of " +
              std::to_string(size) + " values");
    }
  }
  ~Buffer() {PyBuffer_Release(&view_);}
  Buffer(const Buffer &) = delete;
  Buffer & operator=(const Buffer &) = delete;
  double * data() {return static_cast<double *>(view_.buf);}

private:
  Py_buffer view_;
};

// Holds the GIL until `release`, then lets it go for the rest of its lifetime (restored on
// any exit, exceptions included).
class GilRelease
{
public:
  GilRelease() = default;
  ~GilRelease()
  {
    if (state_ != nullptr) {
      PyEval_RestoreThread(state_);
    }
  }
  GilRelease(const GilRelease &) = delete;
  GilRelease & operator=(const GilRelease &) = delete;
  void release()
  {
    if (state_ == nullptr) {
      state_ = PyEval_SaveThread();
    }
  }

private:
  PyThreadState * state_ = nullptr;
};

// How long a search keeps the GIL before it lets other Python threads run. Most solves end
// well within it, and giving the GIL away and taking it back costs a busy process (a node
// whose executor threads wait on it) more than such a solve; a long search (restarts, a
// timeout of seconds) releases it after this and runs beside the other threads.
constexpr auto kGilHold = std::chrono::milliseconds(1);

// The clock is read before every kClockEvery-th trial of an attempt (Search.attempt reads
// it before every trial): a trial takes about 1.5 us on a 6-7-joint arm, and reading the
// clock every time cost 2% of a solve, so a deadline may pass by up to 3 trials.
constexpr long kClockEvery = 4;

VectorXd to_vector(const bp::object & object, Py_ssize_t size, const char * name)
{
  Buffer buffer(object, size, false, name);
  return Eigen::Map<VectorXd>(buffer.data(), size);
}

// The integers of a Python sequence (a tuple of ints).
std::vector<Index> to_indices(const bp::object & sequence)
{
  Py_ssize_t size = bp::len(sequence);
  std::vector<Index> indices(size);
  for (Py_ssize_t i = 0; i < size; ++i) {
    indices[i] = bp::extract<long>(sequence[i]);
  }
  return indices;
}

// Why the search gave its answer, and the verification of the theta it returned; the
// Python side's name is SearchOutcome (attributes read by name).
struct SearchOutcome
{
  long attempts_started = 0;  // the seed's attempt included
  long iterations = 0;  // trial evaluations over every attempt
  bool timed_out = false;  // the deadline stopped the search
  bool complete = false;  // ended, or every attempt allowed ran: out_theta is written
  bool found = false;  // a verified solution was kept (else out_theta is the best effort)
  bool success = false;  // out_theta's verification (meaningful once complete)
  double position_error = std::numeric_limits<double>::quiet_NaN();  // [m]
  double orientation_error = std::numeric_limits<double>::quiet_NaN();  // [rad]
};

// The SearchOutcome fields in the order of a row of search_many's out_outcomes (the
// module's OUTCOME_FIELDS, by which the Python side reads the columns).
constexpr const char * kOutcomeFields[] = {
  "attempts_started", "iterations", "timed_out", "complete", "found", "success",
  "position_error", "orientation_error"};
constexpr Py_ssize_t kOutcomeSize = sizeof(kOutcomeFields) / sizeof(kOutcomeFields[0]);

// Write outcome into row (kOutcomeSize,), in kOutcomeFields' order (flags as 0 or 1).
void write_outcome(const SearchOutcome & outcome, double * row)
{
  row[0] = static_cast<double>(outcome.attempts_started);
  row[1] = static_cast<double>(outcome.iterations);
  row[2] = outcome.timed_out;
  row[3] = outcome.complete;
  row[4] = outcome.found;
  row[5] = outcome.success;
  row[6] = outcome.position_error;
  row[7] = outcome.orientation_error;
}

// The targets of one batch, shared by the worker threads that solve it: each takes the
// next index in turn (so a worker slowed by the machine's load takes fewer).
class TargetQueue
{
public:
  long take() {return next_.fetch_add(1, std::memory_order_relaxed);}

private:
  std::atomic<long> next_{0};
};

// The kernels below take their sizes as template arguments where the dispatchers give them
// (M joints, N residual rows; 0: the runtime size), so that the compiler unrolls the loops of
// a 6- or 7-joint arm; the order of every floating-point operation is the same either way.

// The LDL^T factor of the symmetric (m, m) column-major matrix a + diag(shift + penalty)
// (penalty: m values, or null for none): L's strict lower triangle into l, D into l's
// diagonal and 1 / D into inverse_pivots (false when a pivot is <= 0, as Eigen's LLT's);
// scaled (m,): scratch. No square roots: at m <= ~20 plain loops beat Eigen's blocked code.
template<int M>
bool cholesky_of(
  Index size, const double * a, double shift, const double * penalty, double * l,
  double * inverse_pivots, double * scaled)
{
  const Index m = M > 0 ? M : size;
  for (Index j = 0; j < m; ++j) {
    double * column = l + j * m;
    double pivot = a[j * m + j] + shift;
    if (penalty != nullptr) {
      pivot += penalty[j];
    }
    for (Index k = 0; k < j; ++k) {
      scaled[k] = l[k * m + j] * l[k * m + k];  // L_jk D_k
      pivot -= l[k * m + j] * scaled[k];
    }
    if (!(pivot > 0.0)) {
      return false;
    }
    column[j] = pivot;
    const double inverse = 1.0 / pivot;
    inverse_pivots[j] = inverse;
    for (Index i = j + 1; i < m; ++i) {
      double value = a[j * m + i];
      for (Index k = 0; k < j; ++k) {
        value -= l[k * m + i] * scaled[k];
      }
      column[i] = value * inverse;
    }
  }
  return true;
}

// x = (L D L^T)^-1 b (m,) for the factor of `cholesky_of`. Both passes sum each x_i in a
// register (x_i = b_i - L_i0 x_0 - L_i1 x_1 ...): updating x in memory column by column
// made every vector load wait on the stores before it.
template<int M>
void cholesky_solve_of(
  Index size, const double * l, const double * inverse_pivots, const double * b, double * x)
{
  const Index m = M > 0 ? M : size;
  for (Index i = 0; i < m; ++i) {
    double value = b[i];
    for (Index k = 0; k < i; ++k) {
      value -= l[k * m + i] * x[k];
    }
    x[i] = value;
  }
  for (Index i = m - 1; i >= 0; --i) {
    const double * column = l + i * m;
    double value = x[i] * inverse_pivots[i];
    for (Index k = i + 1; k < m; ++k) {
      value -= column[k] * x[k];
    }
    x[i] = value;
  }
}

// normal = J^T J (m, m) and gradient = J^T e (m,) of the (n, m) column-major jacobian, by
// dot products of its contiguous columns (the lower triangle, mirrored).
template<int M, int N>
void normal_equations_of(
  Index columns, Index rows, const double * jacobian, const double * e, double * normal,
  double * gradient)
{
  const Index m = M > 0 ? M : columns;
  const Index n = N > 0 ? N : rows;
  for (Index j = 0; j < m; ++j) {
    const double * column_j = jacobian + j * n;
    for (Index i = j; i < m; ++i) {
      const double * column_i = jacobian + i * n;
      double value = 0.0;
      for (Index r = 0; r < n; ++r) {
        value += column_i[r] * column_j[r];
      }
      normal[j * m + i] = value;
      normal[i * m + j] = value;
    }
    double value = 0.0;
    for (Index r = 0; r < n; ++r) {
      value += column_j[r] * e[r];
    }
    gradient[j] = value;
  }
}

// The LDL^T factor of the symmetric (m, m) matrix a + diag(shift + penalty) into l and
// inverse_pivots (`cholesky_of`); penalty: null or m values. False when a pivot is <= 0.
bool cholesky(
  const MatrixXd & a, double shift, const double * penalty, MatrixXd & l,
  VectorXd & inverse_pivots, VectorXd & scaled)
{
  const double * values = a.data();
  double * factor = l.data();
  double * inverse = inverse_pivots.data();
  switch (a.rows()) {
    case 6: return cholesky_of<6>(6, values, shift, penalty, factor, inverse, scaled.data());
    case 7: return cholesky_of<7>(7, values, shift, penalty, factor, inverse, scaled.data());
    default:
      return cholesky_of<0>(a.rows(), values, shift, penalty, factor, inverse, scaled.data());
  }
}

// x = (L D L^T)^-1 b for the factor of `cholesky`.
void cholesky_solve(
  const MatrixXd & l, const VectorXd & inverse_pivots, const VectorXd & b, VectorXd & x)
{
  switch (l.rows()) {
    case 6: return cholesky_solve_of<6>(6, l.data(), inverse_pivots.data(), b.data(), x.data());
    case 7: return cholesky_solve_of<7>(7, l.data(), inverse_pivots.data(), b.data(), x.data());
    default:
      return cholesky_solve_of<0>(
        l.rows(), l.data(), inverse_pivots.data(), b.data(), x.data());
  }
}

// normal = J^T J and gradient = J^T e of jacobian (n, m) and e (n,): at n <= 12 rows dot
// products of columns beat Eigen's general product.
void normal_equations(
  const MatrixXd & jacobian, const VectorXd & e, MatrixXd & normal, VectorXd & gradient)
{
  const Index m = jacobian.cols(), n = jacobian.rows();
  const double * j = jacobian.data();
  if (n == 6 && m == 6) {
    normal_equations_of<6, 6>(m, n, j, e.data(), normal.data(), gradient.data());
  } else if (n == 6 && m == 7) {
    normal_equations_of<7, 6>(m, n, j, e.data(), normal.data(), gradient.data());
  } else {
    normal_equations_of<0, 0>(m, n, j, e.data(), normal.data(), gradient.data());
  }
}

// One evaluated configuration: theta, raw stacked error, weighted residual and Jacobian.
struct State
{
  VectorXd theta;
  VectorXd raw;
  VectorXd e;
  MatrixXd J;
  double energy = 0.0;
};

// The compiled search of one Problem (one set of tips and weights) with the LM step.
class LMSearch
{
public:
  // model: pinocchio.Model (the reduced model, copied); spec: a CompiledSearchSpec
  // (ik_service/solvers/compiled.py), read by field name.
  LMSearch(const bp::object & model, const bp::object & spec)
  : model_(bp::extract<const pinocchio::Model &>(model)()), data_(model_), check_data_(model_)
  {
    m_ = bp::extract<Index>(spec.attr("m"));
    k_ = bp::extract<Index>(spec.attr("k"));
    n_ = bp::extract<Index>(spec.attr("n"));
    if (model_.nv != m_) {
      throw std::invalid_argument("the model's nv differs from m");
    }
    frame_ids_.clear();
    for (Index id : to_indices(spec.attr("frame_ids"))) {
      if (id < 0 || id >= static_cast<Index>(model_.nframes)) {
        throw std::invalid_argument("frame id out of range");
      }
      frame_ids_.push_back(static_cast<pinocchio::FrameIndex>(id));
    }
    if (static_cast<Index>(frame_ids_.size()) != k_) {
      throw std::invalid_argument("frame_ids must have k values");
    }
    std::vector<Index> q_index = to_indices(spec.attr("q_index"));
    bp::object continuous = spec.attr("continuous");
    if (static_cast<Index>(q_index.size()) != m_ || bp::len(continuous) != m_) {
      throw std::invalid_argument("q_index and continuous must have m values");
    }
    for (Index j = 0; j < m_; ++j) {
      if (bp::extract<bool>(continuous[j])) {
        cont_theta_.push_back(j);
        cont_q_.push_back(q_index[j]);
      } else {
        scalar_theta_.push_back(j);
        scalar_q_.push_back(q_index[j]);
      }
    }
    lower_ = to_vector(spec.attr("lower"), m_, "lower");
    upper_ = to_vector(spec.attr("upper"), m_, "upper");
    has_limits_ = (lower_.array().isFinite() || upper_.array().isFinite()).any();
    bp::object world_in_base = spec.attr("world_in_base");
    transform_ = !world_in_base.is_none();
    if (transform_) {
      VectorXd values = to_vector(world_in_base, 16, "world_in_base");
      Eigen::Matrix4d h = Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(
        values.data());
      world_in_base_ = pinocchio::SE3(h.topLeftCorner<3, 3>(), h.topRightCorner<3, 1>());
    }
    VectorXd supports = to_vector(spec.attr("supports"), k_ * m_, "supports");
    supports_ = Eigen::Map<RowMatrixXd>(supports.data(), k_, m_);
    VectorXd has_rotation = to_vector(spec.attr("has_rotation"), k_, "has_rotation");
    has_rotation_.assign(has_rotation.data(), has_rotation.data() + k_);
    unit_ = bp::extract<bool>(spec.attr("unit_weights"));
    rows_ = to_indices(spec.attr("rows"));
    scale_rows_ = to_vector(spec.attr("row_scale"), n_, "row_scale");
    mask_ = to_vector(spec.attr("mask"), 6 * k_, "mask");
    axis_tolerance_ = to_vector(spec.attr("axis_tolerance"), 6 * k_, "axis_tolerance");
    norm_tolerance_ = to_vector(spec.attr("norm_tolerance"), 2 * k_, "norm_tolerance");
    norm_tolerance2_ = norm_tolerance_.cwiseProduct(norm_tolerance_);  // the loop's squares
    damping_ = bp::extract<double>(spec.attr("damping"));
    max_iterations_ = bp::extract<long>(spec.attr("max_iterations"));
    stall_window_ = bp::extract<long>(spec.attr("stall_window"));
    stall_ratio_ = bp::extract<double>(spec.attr("stall_ratio"));
    closest_ = bp::extract<bool>(spec.attr("closest"));
    if (static_cast<Index>(rows_.size()) != n_ || (unit_ && n_ != 6 * k_)) {
      throw std::invalid_argument("rows must have n values (6 k with unit weights)");
    }

    positions_.assign(k_, Eigen::Vector3d::Zero());
    rotations_t_.assign(k_, Eigen::Matrix3d::Identity());
    q_ = VectorXd::Zero(model_.nq);
    frame_jacobian_ = MatrixXd::Zero(6, m_);
    stacked_ = MatrixXd::Zero(6 * k_, m_);
    for (State * state : {&current_, &trial_}) {
      state->theta = VectorXd::Zero(m_);
      state->raw = VectorXd::Zero(6 * k_);
      state->e = VectorXd::Zero(n_);
      state->J = MatrixXd::Zero(n_, m_);
    }
    normal_ = MatrixXd::Zero(m_, m_);
    scaled_ = VectorXd::Zero(m_);
    gradient_ = VectorXd::Zero(m_);
    step_ = VectorXd::Zero(m_);
    clamped_ = VectorXd::Zero(m_);
    normal_step_ = VectorXd::Zero(m_);
    penalty_ = VectorXd::Zero(m_);
    rhs_ = VectorXd::Zero(m_);
    factor_ = MatrixXd::Zero(m_, m_);
    inverse_pivots_ = VectorXd::Zero(m_);
    check_q_ = VectorXd::Zero(model_.nq);
    check_raw_ = VectorXd::Zero(6 * k_);
    seed_ = VectorXd::Zero(m_);
    candidate_ = VectorXd::Zero(m_);
    solution_ = VectorXd::Zero(m_);
    solution_raw_ = VectorXd::Zero(6 * k_);
    best_ = VectorXd::Zero(m_);
  }

  // Pinocchio's q (nq,) of theta (m,): a continuous joint is (cos, sin).
  void to_q(const VectorXd & theta, VectorXd & q) const
  {
    for (std::size_t i = 0; i < scalar_theta_.size(); ++i) {
      q[scalar_q_[i]] = theta[scalar_theta_[i]];
    }
    for (std::size_t i = 0; i < cont_theta_.size(); ++i) {
      double angle = theta[cont_theta_[i]];
      q[cont_q_[i]] = std::cos(angle);
      q[cont_q_[i] + 1] = std::sin(angle);
    }
  }

  // Evaluate the stacked error of theta (m,) into raw (6k,), its Jacobian (6k, m).
  void kinematics(const VectorXd & theta, VectorXd & raw, MatrixXd & stacked)
  {
    to_q(theta, q_);
    pinocchio::computeJointJacobians(model_, data_, q_);
    for (Index t = 0; t < k_; ++t) {
      pinocchio::SE3 placement = pinocchio::updateFramePlacement(model_, data_, frame_ids_[t]);
      if (k_ > 1) {  // the columns a frame's joints leave unwritten stay zero
        frame_jacobian_.setZero();
      }
      pinocchio::getFrameJacobian(
        model_, data_, frame_ids_[t], pinocchio::LOCAL_WORLD_ALIGNED, frame_jacobian_);
      if (transform_) {
        placement = world_in_base_.act(placement);
        const Eigen::Matrix3d & rotation = world_in_base_.rotation();
        frame_jacobian_.topRows<3>() = (rotation * frame_jacobian_.topRows<3>()).eval();
        frame_jacobian_.bottomRows<3>() = (rotation * frame_jacobian_.bottomRows<3>()).eval();
      }
      raw.segment<3>(6 * t) = placement.translation() - positions_[t];
      auto block = stacked.middleRows<6>(6 * t);
      block.topRows<3>() = frame_jacobian_.topRows<3>();
      if (has_rotation_[t] != 0.0) {
        Eigen::Matrix3d rotation_error = placement.rotation() * rotations_t_[t];
        // log3 through the error's quaternion: the vector of the matrix log3 (Python's) to
        // rounding, for one atan2 where the branch-free matrix log3 evaluates its near-pi
        // branches every call (about 10% of a solve); `verify` keeps the matrix log3
        double angle;
        Eigen::Vector3d log = pinocchio::quaternion::log3(
          Eigen::Quaterniond(rotation_error), angle);
        raw.segment<3>(6 * t + 3) = log;
        Eigen::Matrix3d jlog;
        pinocchio::Jlog3(angle, log, jlog);  // from log3's angle: no second log3
        block.bottomRows<3>().noalias() = jlog.transpose() * frame_jacobian_.bottomRows<3>();
      } else {
        raw.segment<3>(6 * t + 3).setZero();
        block.bottomRows<3>() = frame_jacobian_.bottomRows<3>();
      }
      if (k_ > 1) {
        for (Index j = 0; j < m_; ++j) {
          if (supports_(t, j) == 0.0) {
            block.col(j).setZero();
          }
        }
      }
    }
  }

  void evaluate(State & state)
  {
    if (unit_) {
      kinematics(state.theta, state.raw, state.J);
      state.e = state.raw;
    } else {
      kinematics(state.theta, state.raw, stacked_);
      for (Index r = 0; r < n_; ++r) {
        state.e[r] = state.raw[rows_[r]] * scale_rows_[r];
        state.J.row(r) = stacked_.row(rows_[r]) * scale_rows_[r];
      }
    }
    state.energy = 0.5 * state.e.squaredNorm();
  }

  bool converged(const VectorXd & raw) const
  {
    for (Index t = 0; t < k_; ++t) {
      double position = 0.0, rotation = 0.0;
      for (Index i = 0; i < 6; ++i) {
        double masked = raw[6 * t + i] * mask_[6 * t + i];
        if (!(std::abs(masked) <= axis_tolerance_[6 * t + i])) {
          return false;
        }
        (i < 3 ? position : rotation) += masked * masked;
      }
      if (!(position <= norm_tolerance2_[2 * t] && rotation <= norm_tolerance2_[2 * t + 1])) {
        return false;
      }
    }
    return true;
  }

  // normal_ = J^T J, gradient_ = J^T e and scale_ = 1 + max diag J^T J of current_.
  void current_normal_equations()
  {
    normal_equations(current_.J, current_.e, normal_, gradient_);
    scale_ = 1.0 + normal_.diagonal().maxCoeff();
    normal_valid_ = true;
  }

  // The trial theta from current_ into trial_.theta; false once lambda > 1e12.
  bool propose()
  {
    if (!normal_valid_) {
      current_normal_equations();
    }
    while (true) {
      if (lambda_ > 1e12) {
        return false;
      }
      lambda_ = std::max(lambda_, 1e-12 * scale_);
      if (cholesky(normal_, lambda_, nullptr, factor_, inverse_pivots_, scaled_)) {
        break;
      }
      lambda_ *= 10.0;
    }
    const VectorXd & theta = current_.theta;
    VectorXd & trial = trial_.theta;
    cholesky_solve(factor_, inverse_pivots_, gradient_, step_);
    trial = theta - step_;
    if (has_limits_) {
      clamped_ = trial.cwiseMax(lower_).cwiseMin(upper_);
      bool any_held = false;
      for (Index j = 0; j < m_; ++j) {
        penalty_[j] = clamped_[j] != trial[j] ? kHold * scale_ : 0.0;
        any_held = any_held || penalty_[j] != 0.0;
      }
      if (any_held) {
        cholesky(normal_, lambda_, penalty_.data(), factor_, inverse_pivots_, scaled_);
        rhs_ = penalty_.cwiseProduct(clamped_ - theta) - gradient_;
        cholesky_solve(factor_, inverse_pivots_, rhs_, step_);
        trial = (theta + step_).cwiseMax(lower_).cwiseMin(upper_);
      }
    }
    step_ = trial - theta;
    return true;
  }

  bool accept()
  {
    double actual = current_.energy - trial_.energy;
    if (actual > 0.0) {
      normal_step_.noalias() = normal_.lazyProduct(step_);
      double predicted = -(gradient_.dot(step_) + 0.5 * step_.dot(normal_step_));
      if (predicted > 0.0) {
        double rho = actual / predicted;
        double cube = 2.0 * rho - 1.0;
        lambda_ *= std::max(1.0 / 3.0, 1.0 - cube * cube * cube);
      } else {
        lambda_ /= 3.0;
      }
      nu_ = 2.0;
      return true;
    }
    lambda_ *= nu_;
    nu_ *= 2.0;
    return false;
  }

  // One attempt from current_.theta; returns (converged, timed_out), counts iterations.
  std::pair<bool, bool> attempt(Clock::time_point deadline, long & iterations)
  {
    evaluate(current_);
    current_normal_equations();
    lambda_ = damping_ * scale_;  // LevenbergMarquardt.reset
    nu_ = 2.0;
    iterations = 0;
    double window_energy = current_.energy;
    while (true) {
      if (converged(current_.raw)) {
        return {true, false};
      }
      if (iterations >= max_iterations_) {
        return {false, false};
      }
      if (iterations % kClockEvery == 0) {
        Clock::time_point now = Clock::now();
        if (now >= deadline) {
          return {false, true};
        }
        if (gil_ != nullptr && now >= gil_until_) {
          gil_->release();
        }
      }
      if (!propose()) {
        return {false, false};
      }
      ++iterations;
      evaluate(trial_);
      if (accept()) {
        std::swap(current_, trial_);
        normal_valid_ = false;
      }
      if (iterations % stall_window_ == 0) {
        if (current_.energy > stall_ratio_ * window_energy) {
          return {false, false};
        }
        window_energy = current_.energy;
      }
    }
  }

  // Continuous joints of theta (m,) moved within pi of the seed, as Search.unwrap does it (Python's float modulo: the remainder takes the divisor's sign).
  void unwrap(VectorXd & theta) const
  {
    const double two_pi = 2.0 * M_PI;
    for (Index i : cont_theta_) {
      double remainder = std::fmod(theta[i] - seed_[i] + M_PI, two_pi);
      if (remainder != 0.0) {
        if (remainder < 0.0) {
          remainder += two_pi;
        }
      } else {
        remainder = std::copysign(0.0, two_pi);
      }
      theta[i] = seed_[i] + remainder - M_PI;
    }
  }

  // result.py's `verify`: theta (m,) within the limits, and a fresh FK on check_data_ (not
  // the loop's Data) meeting every target's tolerances on its weighted axes. Writes the raw
  // error twists (6k,) into raw; returns (success, position error [m], orientation error
  // [rad]), the errors the largest over the targets of the norms over weighted axes.
  std::tuple<bool, double, double> verify(const VectorXd & theta, VectorXd & raw)
  {
    bool success = true;
    for (Index j = 0; j < m_; ++j) {
      success = success && lower_[j] <= theta[j] && theta[j] <= upper_[j];
    }
    to_q(theta, check_q_);
    pinocchio::forwardKinematics(model_, check_data_, check_q_);
    double position_error = 0.0, orientation_error = 0.0;
    for (Index t = 0; t < k_; ++t) {
      pinocchio::SE3 placement = pinocchio::updateFramePlacement(
        model_, check_data_, frame_ids_[t]);
      if (transform_) {
        placement = world_in_base_.act(placement);
      }
      raw.segment<3>(6 * t) = placement.translation() - positions_[t];
      raw.segment<3>(6 * t + 3) = pinocchio::log3(
        (placement.rotation() * rotations_t_[t]).eval());
      double position = 0.0, rotation = 0.0;
      for (Index i = 0; i < 6; ++i) {
        double masked = raw[6 * t + i] * mask_[6 * t + i];
        success = success && std::abs(masked) <= axis_tolerance_[6 * t + i];
        (i < 3 ? position : rotation) += masked * masked;
      }
      position = std::sqrt(position);
      rotation = std::sqrt(rotation);
      success = success && position <= norm_tolerance_[2 * t] &&
        rotation <= norm_tolerance_[2 * t + 1];
      position_error = std::max(position_error, position);
      orientation_error = std::max(orientation_error, rotation);
    }
    return {success, position_error, orientation_error};
  }

  // Search.keep_solution for the converged attempt's theta: unwrap, verify, keep it if
  // it is the first verified one or (closest) nearer the seed. Returns whether to stop.
  bool keep_solution(const VectorXd & theta)
  {
    candidate_ = theta;
    unwrap(candidate_);
    std::tuple<bool, double, double> checked = verify(candidate_, check_raw_);
    if (!std::get<0>(checked)) {
      return false;
    }
    double distance = (candidate_ - seed_).norm();
    if (!found_ || (closest_ && distance < solution_distance_)) {
      found_ = true;
      solution_ = candidate_;
      solution_raw_ = check_raw_;
      solution_checked_ = checked;
      solution_distance_ = distance;
    }
    return !closest_;
  }

  // Search: aim at poses (k, 4, 4) [target_in_base, in order], then run attempts from
  // seed (m,) and from the rows of starts (a, m), of at most `attempts` in all, until a
  // verified solution ends the search (the first one, or with solution_choice 'closest'
  // none does), the starts run out or the deadline (remaining [s] from now) passes. The
  // seed is clamped to the limits; the deadline is checked before every start but the
  // seed, as Search.run checks it before a restart. When the search is complete (ended, or
  // every attempt allowed ran) the theta to return is written into out_theta (m,): the
  // verified solution, else the unwrapped best effort (smallest energy), with its
  // verification's raw error twists into out_errors (6k,). Returns the SearchOutcome;
  // `resume` goes on from more starts while it is not complete.
  SearchOutcome search(
    const bp::object & poses, const bp::object & seed, const bp::object & starts,
    long attempts, double remaining, const bp::object & out_theta, const bp::object & out_errors)
  {
    Buffer pose_buffer(poses, 16 * k_, false, "poses");
    Buffer seed_buffer(seed, m_, false, "seed");
    if (!Eigen::Map<const VectorXd>(seed_buffer.data(), m_).allFinite()) {
      throw std::invalid_argument("seed must be finite");
    }
    return run(&pose_buffer, &seed_buffer, attempts, starts, remaining, out_theta, out_errors);
  }

  // Go on with a search that is not complete, from the rows of starts (a, m); as `search`.
  SearchOutcome resume(
    const bp::object & starts, double remaining, const bp::object & out_theta,
    const bp::object & out_errors)
  {
    return run(nullptr, nullptr, 0, starts, remaining, out_theta, out_errors);
  }

private:
  // The body of `search` (poses and seed given: a new search) and of `resume` (null).
  SearchOutcome run(
    Buffer * poses, Buffer * seed, long attempts, const bp::object & starts, double remaining,
    const bp::object & out_theta, const bp::object & out_errors)
  {
    Py_ssize_t size = PyObject_Size(starts.ptr());
    if (size < 0) {
      bp::throw_error_already_set();
    }
    Buffer start_buffer(starts, size * m_, false, "starts");
    Buffer theta_buffer(out_theta, m_, true, "out_theta");
    Buffer errors_buffer(out_errors, 6 * k_, true, "out_errors");
    SearchOutcome outcome;
    {
      GilRelease gil;  // declared first: the lock is released before the GIL returns
      if (!mutex_.try_lock()) {  // never wait on the lock while holding the GIL
        gil.release();
        mutex_.lock();
      }
      std::lock_guard<std::mutex> lock(mutex_, std::adopt_lock);
      Clock::time_point now = Clock::now();
      if (poses != nullptr) {
        aim(poses->data(), Eigen::Map<const VectorXd>(seed->data(), m_), attempts);
      } else if (started_ == 0 || searched_) {
        throw std::invalid_argument("resume needs a search that is not complete");
      }
      gil_ = &gil;
      // a resume goes on with a search already past its first millisecond: no GIL hold
      gil_until_ = poses != nullptr ? now + kGilHold : now;
      outcome = attempts_from(
        start_buffer.data(), size, poses != nullptr, deadline_after(now, remaining),
        theta_buffer.data(), errors_buffer.data());
      gil_ = nullptr;
    }
    return outcome;
  }

  // The deadline `remaining` [s] after `now`.
  static Clock::time_point deadline_after(Clock::time_point now, double remaining)
  {
    return now + std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(std::min(remaining, 1e9)));
  }

  // The attempts of an aimed search (Search.run's loop): from the seed first when
  // `from_seed`, then from the `size` rows of starts (m each), while attempts remain,
  // until a verified solution ends it or the deadline passes; once complete, the answer
  // into theta (m) and errors (6k). The caller holds the lock.
  SearchOutcome attempts_from(
    const double * starts, Py_ssize_t size, bool from_seed, Clock::time_point deadline,
    double * theta, double * errors)
  {
    SearchOutcome outcome;
    bool done = false;
    for (Py_ssize_t a = from_seed ? -1 : 0; a < size && started_ < attempts_; ++a) {
      if (a >= 0 && Clock::now() >= deadline) {
        outcome.timed_out = true;
        break;
      }
      ++started_;
      if (a < 0) {
        current_.theta = seed_;
      } else {
        current_.theta = Eigen::Map<const VectorXd>(starts + a * m_, m_);
      }
      long attempt_iterations = 0;
      std::pair<bool, bool> ended = attempt(deadline, attempt_iterations);
      iterations_ += attempt_iterations;
      if (!has_best_ || current_.energy < best_energy_) {
        has_best_ = true;
        best_energy_ = current_.energy;
        best_ = current_.theta;
      }
      if (ended.first && keep_solution(current_.theta)) {
        done = true;
        break;
      }
      if (ended.second) {
        outcome.timed_out = true;
        break;
      }
    }
    outcome.complete = done || outcome.timed_out || started_ >= attempts_;
    if (outcome.complete) {
      std::tie(outcome.success, outcome.position_error, outcome.orientation_error) =
        finish(theta, errors);
      searched_ = true;
    }
    outcome.attempts_started = started_;
    outcome.iterations = iterations_;
    outcome.found = found_;
    return outcome;
  }

public:
  // One worker of a batch of independent searches, with the GIL released throughout:
  // poses (count, k, 4, 4), seeds (count, m), the same starts (a, m) and attempts for each,
  // each search with `timeout` [s] from its own start. Takes the index of its next search
  // from queue (shared with the batch's other workers, each on an LMSearch of its own) until
  // none is left, and writes that search's rows of out_theta (count, m), out_errors
  // (count, k, 6) and out_outcomes (count, len(OUTCOME_FIELDS)), its SearchOutcome. A
  // search that is not complete after the starts (it needs more restarts than were handed
  // over) is left so (complete 0, its theta and errors unwritten): run it again on its own
  // with `search` and `resume`. For CompiledSearch.search_many (solve_batch).
  void search_many(
    TargetQueue & queue, const bp::object & poses, const bp::object & seeds,
    const bp::object & starts, long attempts, double timeout, const bp::object & out_theta,
    const bp::object & out_errors, const bp::object & out_outcomes)
  {
    Py_ssize_t count = PyObject_Size(seeds.ptr());
    Py_ssize_t size = PyObject_Size(starts.ptr());
    if (count < 0 || size < 0) {
      bp::throw_error_already_set();
    }
    Buffer pose_buffer(poses, count * 16 * k_, false, "poses");
    Buffer seed_buffer(seeds, count * m_, false, "seeds");
    Buffer start_buffer(starts, size * m_, false, "starts");
    Buffer theta_buffer(out_theta, count * m_, true, "out_theta");
    Buffer errors_buffer(out_errors, count * 6 * k_, true, "out_errors");
    Buffer outcome_buffer(out_outcomes, count * kOutcomeSize, true, "out_outcomes");
    if (!Eigen::Map<const VectorXd>(seed_buffer.data(), count * m_).allFinite()) {
      throw std::invalid_argument("seeds must be finite");
    }
    GilRelease gil;
    gil.release();
    std::lock_guard<std::mutex> lock(mutex_);
    for (long i = queue.take(); i < count; i = queue.take()) {
      Clock::time_point deadline = deadline_after(Clock::now(), timeout);
      aim(pose_buffer.data() + i * 16 * k_,
        Eigen::Map<const VectorXd>(seed_buffer.data() + i * m_, m_), attempts);
      SearchOutcome outcome = attempts_from(
        start_buffer.data(), size, true, deadline, theta_buffer.data() + i * m_,
        errors_buffer.data() + i * 6 * k_);
      write_outcome(outcome, outcome_buffer.data() + i * kOutcomeSize);
    }
  }

private:
  // Begin a search: aim at poses (16 k row-major values), clamp the seed to the limits and
  // forget the last search's solution and best effort.
  void aim(const double * poses, const Eigen::Map<const VectorXd> & seed, long attempts)
  {
    for (Index t = 0; t < k_; ++t) {
      Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>> pose(poses + 16 * t);
      positions_[t] = pose.topRightCorner<3, 1>();
      rotations_t_[t] = pose.topLeftCorner<3, 3>().transpose();
    }
    seed_ = seed.cwiseMax(lower_).cwiseMin(upper_);
    attempts_ = attempts;
    started_ = 0;
    iterations_ = 0;
    found_ = false;
    has_best_ = false;
    searched_ = false;
    solution_distance_ = std::numeric_limits<double>::infinity();
  }

  // The theta to return (m,) into theta (the verified solution, else the unwrapped best
  // effort, verified here) and its verification's raw error twists (6k,) into errors;
  // verify's tuple.
  std::tuple<bool, double, double> finish(double * theta, double * errors)
  {
    if (found_) {
      Eigen::Map<VectorXd>(theta, m_) = solution_;
      Eigen::Map<VectorXd>(errors, 6 * k_) = solution_raw_;
      return solution_checked_;
    }
    candidate_ = best_;
    unwrap(candidate_);
    std::tuple<bool, double, double> checked = verify(candidate_, check_raw_);
    Eigen::Map<VectorXd>(theta, m_) = candidate_;
    Eigen::Map<VectorXd>(errors, 6 * k_) = check_raw_;
    return checked;
  }

public:
  // `verify` of theta (m,) for the tests, with out_errors (6k,) the raw error twists.
  bp::tuple check(const bp::object & theta, const bp::object & out_errors)
  {
    std::lock_guard<std::mutex> lock(mutex_);
    VectorXd values = to_vector(theta, m_, "theta");
    Buffer errors_buffer(out_errors, 6 * k_, true, "out_errors");
    VectorXd raw(6 * k_);
    std::tuple<bool, double, double> checked = verify(values, raw);
    Eigen::Map<VectorXd>(errors_buffer.data(), 6 * k_) = raw;
    return bp::make_tuple(std::get<0>(checked), std::get<1>(checked), std::get<2>(checked));
  }

  // The kinematics of theta (m,) for the tests: (raw (6k,), stacked Jacobian (6k, m)),
  // written into out_raw and out_jacobian (row-major).
  void stacked_kinematics(
    const bp::object & theta, const bp::object & out_raw, const bp::object & out_jacobian)
  {
    std::lock_guard<std::mutex> lock(mutex_);
    VectorXd values = to_vector(theta, m_, "theta");
    Buffer raw_buffer(out_raw, 6 * k_, true, "out_raw");
    Buffer jacobian_buffer(out_jacobian, 6 * k_ * m_, true, "out_jacobian");
    VectorXd raw(6 * k_);
    MatrixXd stacked(6 * k_, m_);
    kinematics(values, raw, stacked);
    Eigen::Map<VectorXd>(raw_buffer.data(), 6 * k_) = raw;
    Eigen::Map<RowMatrixXd>(jacobian_buffer.data(), 6 * k_, m_) = stacked;
  }

  // The frame placement (4, 4) and LOCAL_WORLD_ALIGNED Jacobian (6, m) of any frame of the
  // copied model at Pinocchio's q (nq,), for the tests (no base transform).
  void frame_kinematics(
    const bp::object & q, long frame_id, const bp::object & out_placement,
    const bp::object & out_jacobian)
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (frame_id < 0 || frame_id >= static_cast<long>(model_.nframes)) {
      throw std::invalid_argument("frame id out of range");
    }
    VectorXd values = to_vector(q, model_.nq, "q");
    Buffer placement_buffer(out_placement, 16, true, "out_placement");
    Buffer jacobian_buffer(out_jacobian, 6 * m_, true, "out_jacobian");
    pinocchio::computeJointJacobians(model_, data_, values);
    const pinocchio::SE3 & placement = pinocchio::updateFramePlacement(
      model_, data_, static_cast<pinocchio::FrameIndex>(frame_id));
    Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(placement_buffer.data()) =
      placement.toHomogeneousMatrix();
    MatrixXd jacobian = MatrixXd::Zero(6, m_);
    pinocchio::getFrameJacobian(
      model_, data_, static_cast<pinocchio::FrameIndex>(frame_id), pinocchio::LOCAL_WORLD_ALIGNED,
      jacobian);
    Eigen::Map<RowMatrixXd>(jacobian_buffer.data(), 6, m_) = jacobian;
  }

private:
  pinocchio::Model model_;
  pinocchio::Data data_, check_data_;
  std::mutex mutex_;
  Index m_ = 0, k_ = 0, n_ = 0;
  std::vector<pinocchio::FrameIndex> frame_ids_;
  std::vector<Index> scalar_theta_, scalar_q_, cont_theta_, cont_q_, rows_;
  VectorXd lower_, upper_, scale_rows_, mask_, norm_tolerance2_, axis_tolerance_,
    norm_tolerance_;
  bool has_limits_ = false, transform_ = false, unit_ = true;
  pinocchio::SE3 world_in_base_ = pinocchio::SE3::Identity();
  RowMatrixXd supports_;
  std::vector<double> has_rotation_;
  double damping_ = 0.0, stall_ratio_ = 0.99;
  long max_iterations_ = 100, stall_window_ = 10;
  std::vector<Eigen::Vector3d> positions_;
  std::vector<Eigen::Matrix3d> rotations_t_;
  VectorXd q_;
  MatrixXd frame_jacobian_, stacked_;
  State current_, trial_;
  MatrixXd normal_;
  VectorXd gradient_, step_, clamped_, penalty_, rhs_, normal_step_;
  MatrixXd factor_;
  VectorXd inverse_pivots_, scaled_;  // 1 / D of the factor; the factoring's scratch
  double lambda_ = 0.0, nu_ = 2.0, scale_ = 1.0;
  bool normal_valid_ = false;
  // The search: seed, verification scratch, kept solution and best effort.
  VectorXd check_q_, check_raw_, seed_, candidate_, solution_, solution_raw_, best_;
  std::tuple<bool, double, double> solution_checked_{false, 0.0, 0.0};
  double solution_distance_ = 0.0, best_energy_ = 0.0;
  bool closest_ = false, found_ = false, has_best_ = false, searched_ = false;
  long attempts_ = 0, started_ = 0, iterations_ = 0;
  GilRelease * gil_ = nullptr;  // the running search's, to release after kGilHold
  Clock::time_point gil_until_;
};

void translate_invalid_argument(const std::invalid_argument & error)
{
  PyErr_SetString(PyExc_ValueError, error.what());
}

}  // namespace

BOOST_PYTHON_MODULE(_lm_native)
{
  bp::register_exception_translator<std::invalid_argument>(&translate_invalid_argument);
  bp::class_<SearchOutcome>(
    "SearchOutcome", "How a compiled search ended, and the verification of its answer.",
    bp::no_init)
  .def_readonly("attempts_started", &SearchOutcome::attempts_started)
  .def_readonly("iterations", &SearchOutcome::iterations)
  .def_readonly("timed_out", &SearchOutcome::timed_out)
  .def_readonly("complete", &SearchOutcome::complete)
  .def_readonly("found", &SearchOutcome::found)
  .def_readonly("success", &SearchOutcome::success)
  .def_readonly("position_error", &SearchOutcome::position_error)
  .def_readonly("orientation_error", &SearchOutcome::orientation_error);
  bp::list fields;
  for (const char * field : kOutcomeFields) {
    fields.append(field);
  }
  bp::scope().attr("OUTCOME_FIELDS") = bp::tuple(fields);
  bp::class_<TargetQueue, boost::noncopyable>(
    "TargetQueue", "The targets of one batch, taken in turn by the LMSearch of each worker.",
    bp::init<>(bp::args("self")));
  bp::class_<LMSearch, boost::noncopyable>(
    "LMSearch", "The compiled search with the Levenberg-Marquardt step, on one problem.",
    bp::init<bp::object, bp::object>(bp::args("self", "model", "spec")))
  .def(
    "search", &LMSearch::search,
    bp::args("self", "poses", "seed", "starts", "attempts", "remaining", "out_theta",
    "out_errors"))
  .def(
    "resume", &LMSearch::resume,
    bp::args("self", "starts", "remaining", "out_theta", "out_errors"))
  .def(
    "search_many", &LMSearch::search_many,
    bp::args("self", "queue", "poses", "seeds", "starts", "attempts", "timeout", "out_theta",
    "out_errors", "out_outcomes"))
  .def("check", &LMSearch::check, bp::args("self", "theta", "out_errors"))
  .def(
    "stacked_kinematics", &LMSearch::stacked_kinematics,
    bp::args("self", "theta", "out_raw", "out_jacobian"))
  .def(
    "frame_kinematics", &LMSearch::frame_kinematics,
    bp::args("self", "q", "frame_id", "out_placement", "out_jacobian"));
}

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

// ik_service.solvers._lm_native: the compiled attempt loop of levenberg_marquardt.
//
// A port of ik_service/solvers/levenberg_marquardt.py and of the attempt loop of
// ik_service/solvers/base.py (without the rest-posture pull), on a copy of the Python
// side's reduced Pinocchio model. Python keeps everything else: it builds the start
// configurations (the seed, then the restarts of its seeded RNG), unwraps continuous
// joints and verifies every candidate with its own FK. Arrays cross the boundary as
// C-contiguous float64 buffers; the GIL is released while the attempts run.

#include <Python.h>

#include <boost/python.hpp>

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/spatial.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>
#include <stdexcept>
#include <string>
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

// Releases the GIL for its lifetime (restored on any exit, exceptions included).
class GilRelease
{
public:
  GilRelease()
  : state_(PyEval_SaveThread()) {}
  ~GilRelease() {PyEval_RestoreThread(state_);}
  GilRelease(const GilRelease &) = delete;
  GilRelease & operator=(const GilRelease &) = delete;

private:
  PyThreadState * state_;
};

VectorXd to_vector(const bp::object & object, Py_ssize_t size, const char * name)
{
  Buffer buffer(object, size, false, name);
  return Eigen::Map<VectorXd>(buffer.data(), size);
}

std::vector<Index> to_indices(const bp::object & object, const char * name)
{
  Py_ssize_t size = bp::len(object);
  VectorXd values = to_vector(object, size, name);
  std::vector<Index> indices(size);
  for (Py_ssize_t i = 0; i < size; ++i) {
    indices[i] = static_cast<Index>(values[i]);
  }
  return indices;
}

// Cholesky factor of the symmetric (m, m) matrix a into the lower triangle of l (as Eigen's
// LLT: false when a pivot is <= 0). Plain loops: at m <= ~20 they beat Eigen's blocked code.
bool cholesky(const MatrixXd & a, MatrixXd & l)
{
  const Index m = a.rows();
  for (Index j = 0; j < m; ++j) {
    double * column = &l(0, j);
    double pivot = a(j, j);
    for (Index k = 0; k < j; ++k) {
      pivot -= l(j, k) * l(j, k);
    }
    if (pivot <= 0.0) {
      return false;
    }
    pivot = std::sqrt(pivot);
    column[j] = pivot;
    for (Index i = j + 1; i < m; ++i) {
      double value = a(i, j);
      for (Index k = 0; k < j; ++k) {
        value -= l(i, k) * l(j, k);
      }
      column[i] = value / pivot;
    }
  }
  return true;
}

// x = (l l^T)^-1 b for the factor l of `cholesky`.
void cholesky_solve(const MatrixXd & l, const VectorXd & b, VectorXd & x)
{
  const Index m = l.rows();
  for (Index i = 0; i < m; ++i) {
    double value = b[i];
    for (Index k = 0; k < i; ++k) {
      value -= l(i, k) * x[k];
    }
    x[i] = value / l(i, i);
  }
  for (Index i = m - 1; i >= 0; --i) {
    double value = x[i];
    for (Index k = i + 1; k < m; ++k) {
      value -= l(k, i) * x[k];
    }
    x[i] = value / l(i, i);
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

// The compiled Levenberg-Marquardt attempts on one Problem (one set of tips and weights).
class NativeLM
{
public:
  // model: pinocchio.Model (the reduced model, copied); config: a dict of float64 arrays
  // and numbers built by ik_service.solvers.levenberg_marquardt (see _native_config).
  NativeLM(const bp::object & model, const bp::dict & config)
  : model_(bp::extract<const pinocchio::Model &>(model)()), data_(model_)
  {
    m_ = bp::extract<Index>(config["m"]);
    k_ = bp::extract<Index>(config["k"]);
    n_ = bp::extract<Index>(config["n"]);
    if (model_.nv != m_) {
      throw std::invalid_argument("the model's nv differs from m");
    }
    frame_ids_.clear();
    for (Index id : to_indices(config["frame_ids"], "frame_ids")) {
      if (id < 0 || id >= static_cast<Index>(model_.nframes)) {
        throw std::invalid_argument("frame id out of range");
      }
      frame_ids_.push_back(static_cast<pinocchio::FrameIndex>(id));
    }
    if (static_cast<Index>(frame_ids_.size()) != k_) {
      throw std::invalid_argument("frame_ids must have k values");
    }
    scalar_theta_ = to_indices(config["scalar_theta"], "scalar_theta");
    scalar_q_ = to_indices(config["scalar_q"], "scalar_q");
    cont_theta_ = to_indices(config["cont_theta"], "cont_theta");
    cont_q_ = to_indices(config["cont_q"], "cont_q");
    lower_ = to_vector(config["lower"], m_, "lower");
    upper_ = to_vector(config["upper"], m_, "upper");
    has_limits_ = bp::extract<bool>(config["has_limits"]);
    VectorXd world_in_base = to_vector(config["world_in_base"], 16, "world_in_base");
    transform_ = bp::extract<bool>(config["transform"]);
    Eigen::Matrix4d h = Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(
      world_in_base.data());
    world_in_base_ = pinocchio::SE3(h.topLeftCorner<3, 3>(), h.topRightCorner<3, 1>());
    VectorXd supports = to_vector(config["supports"], k_ * m_, "supports");
    supports_ = Eigen::Map<RowMatrixXd>(supports.data(), k_, m_);
    VectorXd has_rotation = to_vector(config["has_rotation"], k_, "has_rotation");
    has_rotation_.assign(has_rotation.data(), has_rotation.data() + k_);
    unit_ = bp::extract<bool>(config["unit"]);
    rows_ = to_indices(config["rows"], "rows");
    scale_rows_ = to_vector(config["scale"], n_, "scale");
    mask_ = to_vector(config["mask"], 6 * k_, "mask");
    norm_tolerance2_ = to_vector(config["norm_tolerance2"], 2 * k_, "norm_tolerance2");
    axis_tolerance_ = to_vector(config["axis_tolerance"], 6 * k_, "axis_tolerance");
    damping_ = bp::extract<double>(config["damping"]);
    max_iterations_ = bp::extract<long>(config["max_iterations"]);
    stall_window_ = bp::extract<long>(config["stall_window"]);
    stall_ratio_ = bp::extract<double>(config["stall_ratio"]);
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
    damped_ = MatrixXd::Zero(m_, m_);
    gradient_ = VectorXd::Zero(m_);
    step_ = VectorXd::Zero(m_);
    clamped_ = VectorXd::Zero(m_);
    normal_step_ = VectorXd::Zero(m_);
    penalty_ = VectorXd::Zero(m_);
    rhs_ = VectorXd::Zero(m_);
    factor_ = MatrixXd::Zero(m_, m_);
  }

  // poses: (k, 4, 4) target_in_base of the targets, in order.
  void set_targets(const bp::object & poses)
  {
    std::lock_guard<std::mutex> lock(mutex_);
    Buffer buffer(poses, 16 * k_, false, "poses");
    for (Index t = 0; t < k_; ++t) {
      Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>> pose(buffer.data() + 16 * t);
      positions_[t] = pose.topRightCorner<3, 1>();
      rotations_t_[t] = pose.topLeftCorner<3, 3>().transpose();
    }
  }

  // Evaluate the stacked error of theta (m,) into raw (6k,), its Jacobian (6k, m).
  void kinematics(const VectorXd & theta, VectorXd & raw, MatrixXd & stacked)
  {
    for (std::size_t i = 0; i < scalar_theta_.size(); ++i) {
      q_[scalar_q_[i]] = theta[scalar_theta_[i]];
    }
    for (std::size_t i = 0; i < cont_theta_.size(); ++i) {
      double angle = theta[cont_theta_[i]];
      q_[cont_q_[i]] = std::cos(angle);
      q_[cont_q_[i] + 1] = std::sin(angle);
    }
    pinocchio::computeJointJacobians(model_, data_, q_);
    for (Index t = 0; t < k_; ++t) {
      pinocchio::SE3 placement = pinocchio::updateFramePlacement(model_, data_, frame_ids_[t]);
      frame_jacobian_.setZero();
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
        raw.segment<3>(6 * t + 3) = pinocchio::log3(rotation_error);
        Eigen::Matrix3d jlog;
        pinocchio::Jlog3(rotation_error, jlog);
        block.bottomRows<3>() = jlog.transpose() * frame_jacobian_.bottomRows<3>();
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

  // The trial theta from current_ into trial_.theta; false once lambda > 1e12.
  bool propose()
  {
    if (!normal_valid_) {
      normal_.noalias() = current_.J.transpose().lazyProduct(current_.J);
      gradient_.noalias() = current_.J.transpose().lazyProduct(current_.e);
      scale_ = 1.0 + normal_.diagonal().maxCoeff();
      normal_valid_ = true;
    }
    while (true) {
      if (lambda_ > 1e12) {
        return false;
      }
      lambda_ = std::max(lambda_, 1e-12 * scale_);
      damped_ = normal_;
      damped_.diagonal().array() += lambda_;
      if (cholesky(damped_, factor_)) {
        break;
      }
      lambda_ *= 10.0;
    }
    const VectorXd & theta = current_.theta;
    VectorXd & trial = trial_.theta;
    cholesky_solve(factor_, gradient_, step_);
    trial = theta - step_;
    if (has_limits_) {
      clamped_ = trial.cwiseMax(lower_).cwiseMin(upper_);
      bool any_held = false;
      for (Index j = 0; j < m_; ++j) {
        penalty_[j] = clamped_[j] != trial[j] ? kHold * scale_ : 0.0;
        any_held = any_held || penalty_[j] != 0.0;
      }
      if (any_held) {
        damped_.diagonal() += penalty_;
        cholesky(damped_, factor_);
        rhs_ = penalty_.cwiseProduct(clamped_ - theta) - gradient_;
        cholesky_solve(factor_, rhs_, step_);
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
    lambda_ = damping_;
    nu_ = 2.0;
    normal_valid_ = false;
    iterations = 0;
    double window_energy = current_.energy;
    while (true) {
      if (converged(current_.raw)) {
        return {true, false};
      }
      if (iterations >= max_iterations_) {
        return {false, false};
      }
      if (Clock::now() >= deadline) {
        return {false, true};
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

  // Run attempts from the rows of starts (a, m) until one converges, the rows run out or
  // the deadline (remaining [s] from now) passes; before a row other than the first (or
  // the first too when check_first) the deadline is checked, as base.py does before a
  // restart. Writes the final theta of the converged attempt into out_theta (m,) and the
  // theta of the smallest energy over the attempts run into out_best (m,). Returns
  // (attempts started, converged, iterations, timed_out, smallest energy).
  bp::tuple solve(
    const bp::object & starts, bool check_first, double remaining, const bp::object & out_theta,
    const bp::object & out_best)
  {
    Py_ssize_t size = PyObject_Size(starts.ptr());
    if (size < 0) {
      bp::throw_error_already_set();
    }
    Buffer start_buffer(starts, size * m_, false, "starts");
    Buffer theta_buffer(out_theta, m_, true, "out_theta");
    Buffer best_buffer(out_best, m_, true, "out_best");
    Py_ssize_t started = 0;
    bool converged = false, timed_out = false;
    long total_iterations = 0;
    double best_energy = std::numeric_limits<double>::infinity();
    {
      GilRelease released;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        Clock::time_point deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(
          std::chrono::duration<double>(std::min(remaining, 1e9)));
        Eigen::Map<VectorXd> out(theta_buffer.data(), m_), best(best_buffer.data(), m_);
        for (Py_ssize_t a = 0; a < size; ++a) {
          if ((a > 0 || check_first) && Clock::now() >= deadline) {
            timed_out = true;
            break;
          }
          ++started;
          current_.theta = Eigen::Map<const VectorXd>(start_buffer.data() + a * m_, m_);
          long iterations = 0;
          std::pair<bool, bool> outcome = attempt(deadline, iterations);
          total_iterations += iterations;
          if (started == 1 || current_.energy < best_energy) {
            best_energy = current_.energy;
            best = current_.theta;
          }
          if (outcome.first) {
            converged = true;
            out = current_.theta;
            break;
          }
          if (outcome.second) {
            timed_out = true;
            break;
          }
        }
      }
    }
    return bp::make_tuple(started, converged, total_iterations, timed_out, best_energy);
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
  pinocchio::Data data_;
  std::mutex mutex_;
  Index m_ = 0, k_ = 0, n_ = 0;
  std::vector<pinocchio::FrameIndex> frame_ids_;
  std::vector<Index> scalar_theta_, scalar_q_, cont_theta_, cont_q_, rows_;
  VectorXd lower_, upper_, scale_rows_, mask_, norm_tolerance2_, axis_tolerance_;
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
  MatrixXd normal_, damped_;
  VectorXd gradient_, step_, clamped_, penalty_, rhs_, normal_step_;
  MatrixXd factor_;
  double lambda_ = 0.0, nu_ = 2.0, scale_ = 1.0;
  bool normal_valid_ = false;
};

void translate_invalid_argument(const std::invalid_argument & error)
{
  PyErr_SetString(PyExc_ValueError, error.what());
}

}  // namespace

BOOST_PYTHON_MODULE(_lm_native)
{
  bp::register_exception_translator<std::invalid_argument>(&translate_invalid_argument);
  bp::class_<NativeLM, boost::noncopyable>(
    "NativeLM", "The compiled Levenberg-Marquardt attempt loop on one problem.",
    bp::init<bp::object, bp::dict>(bp::args("self", "model", "config")))
  .def("set_targets", &NativeLM::set_targets, bp::args("self", "poses"))
  .def(
    "solve", &NativeLM::solve,
    bp::args("self", "starts", "check_first", "remaining", "out_theta", "out_best"))
  .def(
    "stacked_kinematics", &NativeLM::stacked_kinematics,
    bp::args("self", "theta", "out_raw", "out_jacobian"))
  .def(
    "frame_kinematics", &NativeLM::frame_kinematics,
    bp::args("self", "q", "frame_id", "out_placement", "out_jacobian"));
}

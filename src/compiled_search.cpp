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

// The compiled search (see compiled_search.hpp). What each part mirrors:
//   Search::Search              CompiledSearchSpec.of (compiled.py); the model is copied
//   to_q                        RobotModel.to_pinocchio_q (core/model.py)
//   kinematics, evaluate        PinocchioBackend.solve_kinematics and Problem.evaluate; the
//                               rotation error's log3 through its quaternion (equal to
//                               rounding)
//   converged                   Criterion.met (search.py)
//   attempt                     Search.attempt (the clock read every kClockEvery trials)
//   unwrap, keep_solution       Search.unwrap, Search.keep_solution
//   verify                      result.verify, on a Data of its own (never the loop's)
//   search, resume, attempts_from, finish    Search.run
//   LevenbergMarquardtStep      levenberg_marquardt.py (its Cholesky as L D L^T)
//   BacktrackingStep            line_search.py (BacktrackingMethod)
//   JacobianTransposeStep       jacobian_transpose.py
//   GaussNewtonStep             gauss_newton.py (the Gram matrix's L D L^T; numpy's lstsq
//                               as a complete orthogonal decomposition with its cut-off)
//   LimitHold                   Step.hold_limits (step.py), of LM's and newton's steps
//   DampedLeastSquaresStep      damped_least_squares.py
//   NewtonStep                  newton.py, its Hessian second_order.py's
//                               energy_hessian_term and backend.py's
//                               tip_jacobian_derivatives

#include "compiled_search.hpp"

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/spatial.hpp>

#include <Eigen/Geometry>
#include <Eigen/QR>

#include <algorithm>
#include <cmath>
#include <deque>
#include <limits>
#include <stdexcept>
#include <utility>

namespace ik_service
{
namespace compiled
{

const char * const kMethods[5] = {
  "jacobian_transpose", "gauss_newton", "damped_least_squares", "levenberg_marquardt",
  "newton"};

namespace
{

// The clock is read before every kClockEvery-th trial of an attempt (Search.attempt reads
// it before every trial): a trial takes about 1.5 us on a 6-7-joint arm, and reading the
// clock every time cost 2% of a solve, so a deadline may pass by up to 3 trials.
constexpr long kClockEvery = 4;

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

// The L D L^T factor of the symmetric matrix a + diag(shift + penalty) and its solves.
class Cholesky
{
public:
  explicit Cholesky(Index m)
  : factor_(MatrixXd::Zero(m, m)), inverse_pivots_(VectorXd::Zero(m)), scaled_(VectorXd::Zero(m))
  {
  }
  // Factor a (m, m) + diag(shift + penalty) (penalty: null or m values); false when it is
  // not positive definite.
  bool compute(const MatrixXd & a, double shift, const double * penalty = nullptr)
  {
    const double * values = a.data();
    double * l = factor_.data();
    double * inverse = inverse_pivots_.data();
    switch (a.rows()) {
      case 6: return cholesky_of<6>(6, values, shift, penalty, l, inverse, scaled_.data());
      case 7: return cholesky_of<7>(7, values, shift, penalty, l, inverse, scaled_.data());
      default:
        return cholesky_of<0>(a.rows(), values, shift, penalty, l, inverse, scaled_.data());
    }
  }
  // Whether every pivot of the factor is above rcond times the largest.
  bool conditioned(double rcond) const
  {
    const auto pivots = factor_.diagonal();
    return pivots.minCoeff() > rcond * pivots.maxCoeff();
  }
  // x = the factored matrix^-1 b.
  void solve(const VectorXd & b, VectorXd & x) const
  {
    const double * l = factor_.data();
    const double * inverse = inverse_pivots_.data();
    switch (factor_.rows()) {
      case 6: return cholesky_solve_of<6>(6, l, inverse, b.data(), x.data());
      case 7: return cholesky_solve_of<7>(7, l, inverse, b.data(), x.data());
      default: return cholesky_solve_of<0>(factor_.rows(), l, inverse, b.data(), x.data());
    }
  }

private:
  MatrixXd factor_;
  VectorXd inverse_pivots_, scaled_;
};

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

// numpy.linalg.lstsq(a, b, rcond=None)[0]: the minimal-norm least-squares solution, by a
// complete orthogonal decomposition (a QR with column pivoting, then an RZ of its R) with
// numpy's cut-off, machine precision * max(rows, columns), on the pivots relative to the
// largest: the same solution where the numerical rank is the same (numpy decides it on the
// singular values), at a fraction of an SVD's cost (measured: the SVD took 16 % of
// gauss_newton's time on the UR5, whose mid seed is a wrist singularity).
class LeastSquares
{
public:
  // x (columns,) for a (rows, columns) and b (rows,); the decomposition is kept from call
  // to call (allocated again only when the sizes change).
  void solve(const MatrixXd & a, const VectorXd & b, VectorXd & x)
  {
    decomposition_.setThreshold(
      std::numeric_limits<double>::epsilon() * static_cast<double>(std::max(a.rows(), a.cols())));
    decomposition_.compute(a);
    x = decomposition_.solve(b);
  }

private:
  Eigen::CompleteOrthogonalDecomposition<MatrixXd> decomposition_;
};

// gauss_newton.py's minimum_norm_solution: the minimal-norm least-squares solution x of
// a (n, m) x = rhs. By the LDL^T factor of the Gram matrix G (a a^T for n <= m, x = a^T
// G^-1 rhs; a^T a for n > m, x = G^-1 a^T rhs) where its pivots stay above gram_rcond times
// the largest; else (near a singularity) by `LeastSquares`.
class MinimumNorm
{
public:
  MinimumNorm(Index rows, Index columns, const StepConstants & constants)
  : constants_(constants), cholesky_(std::min(rows, columns)),
    gram_(MatrixXd::Zero(std::min(rows, columns), std::min(rows, columns))),
    projected_(VectorXd::Zero(std::min(rows, columns))),
    solved_(VectorXd::Zero(std::min(rows, columns)))
  {
  }

  // x (m,) for a (n, m) and rhs (n,).
  void solve(const MatrixXd & a, const VectorXd & rhs, VectorXd & x)
  {
    const bool wide = a.rows() <= a.cols();
    const Index size = std::min(a.rows(), a.cols());
    if (gram_.rows() != size) {  // the rest pull's rows came or went
      cholesky_ = Cholesky(size);
      gram_.resize(size, size);
      projected_.resize(size);
      solved_.resize(size);
    }
    if (wide) {
      gram_.noalias() = a * a.transpose();
    } else {
      gram_.noalias() = a.transpose() * a;
    }
    if (cholesky_.compute(gram_, 0.0) && cholesky_.conditioned(constants_.gram_rcond)) {
      if (wide) {
        cholesky_.solve(rhs, solved_);
        x.noalias() = a.transpose() * solved_;
      } else {
        projected_.noalias() = a.transpose() * rhs;
        cholesky_.solve(projected_, x);
      }
      return;
    }
    least_squares_.solve(a, rhs, x);
  }

private:
  const StepConstants & constants_;
  Cholesky cholesky_;
  MatrixXd gram_;
  VectorXd projected_, solved_;
  LeastSquares least_squares_;
};

// Step.hold_limits (step.py): a trial theta + d of a step that solves a d = -g, re-solved
// with the joints it moves past a limit held on that limit by a penalty hold_penalty *
// scale on their diagonal: (a + shift I + P) d = P (clamped - theta) - g, clamped again.
class LimitHold
{
public:
  explicit LimitHold(const StepContext & context)
  : context_(context), clamped_(VectorXd::Zero(context.spec.m)),
    penalty_(VectorXd::Zero(context.spec.m)), rhs_(VectorXd::Zero(context.spec.m)),
    step_(VectorXd::Zero(context.spec.m))
  {
  }

  // trial (m,): theta + d in, held and clamped out (left as it is when every joint stays
  // within its limits); cholesky: refactored with the penalty when a joint is held.
  void apply(
    Cholesky & cholesky, const MatrixXd & a, double shift, double scale,
    const VectorXd & gradient, const VectorXd & theta, VectorXd & trial)
  {
    if (!context_.has_limits) {
      return;
    }
    const SearchSpec & spec = context_.spec;
    clamped_ = trial.cwiseMax(spec.lower).cwiseMin(spec.upper);
    bool any_held = false;
    for (Index j = 0; j < spec.m; ++j) {
      penalty_[j] = clamped_[j] != trial[j] ? spec.constants.hold_penalty * scale : 0.0;
      any_held = any_held || penalty_[j] != 0.0;
    }
    if (any_held) {
      cholesky.compute(a, shift, penalty_.data());
      rhs_ = penalty_.cwiseProduct(clamped_ - theta) - gradient;
      cholesky.solve(rhs_, step_);
      trial = (theta + step_).cwiseMax(spec.lower).cwiseMin(spec.upper);
    }
  }

private:
  const StepContext & context_;
  VectorXd clamped_, penalty_, rhs_, step_;
};

// Levenberg-Marquardt with Nielsen's adaptive damping: LevenbergMarquardt
// (levenberg_marquardt.py), step for step.
class LevenbergMarquardtStep : public Step
{
public:
  explicit LevenbergMarquardtStep(const StepContext & context)
  : spec_(context.spec), m_(spec_.m), cholesky_(m_), hold_(context),
    normal_(MatrixXd::Zero(m_, m_)), gradient_(VectorXd::Zero(m_)), step_(VectorXd::Zero(m_)),
    normal_step_(VectorXd::Zero(m_))
  {
  }

  void reset(const State & state) override
  {
    normal_equations_of_state(state);
    lambda_ = spec_.damping * scale_;
    nu_ = spec_.constants.nu_initial;
  }

  bool propose(const State & state, VectorXd & trial) override
  {
    const StepConstants & c = spec_.constants;
    if (stale_) {
      normal_equations_of_state(state);
    }
    while (true) {
      if (lambda_ > c.lambda_ceiling) {
        return false;
      }
      lambda_ = std::max(lambda_, c.lambda_floor * scale_);
      if (cholesky_.compute(normal_, lambda_)) {
        break;
      }
      lambda_ *= c.lambda_failed_factor;
    }
    const VectorXd & theta = state.theta;
    cholesky_.solve(gradient_, step_);
    trial = theta - step_;
    hold_.apply(cholesky_, normal_, lambda_, scale_, gradient_, theta, trial);
    step_ = trial - theta;
    return true;
  }

  bool accept(const State & state, const State & trial) override
  {
    double actual = state.energy - trial.energy;
    if (actual > 0.0) {
      normal_step_.noalias() = normal_.lazyProduct(step_);
      double predicted = -(gradient_.dot(step_) + 0.5 * step_.dot(normal_step_));
      if (predicted > 0.0) {
        double rho = actual / predicted;
        double cube = 2.0 * rho - 1.0;
        lambda_ *= std::max(spec_.constants.lambda_least_factor, 1.0 - cube * cube * cube);
      } else {
        lambda_ *= spec_.constants.lambda_least_factor;
      }
      nu_ = spec_.constants.nu_initial;
      stale_ = true;
      return true;
    }
    lambda_ *= nu_;
    nu_ *= spec_.constants.nu_growth;
    return false;
  }

private:
  // A = J^T J, g = J^T e and the scale 1 + max diag A of state.
  void normal_equations_of_state(const State & state)
  {
    normal_equations(state.J, state.e, normal_, gradient_);
    scale_ = 1.0 + normal_.diagonal().maxCoeff();
    stale_ = false;
  }

  const SearchSpec & spec_;
  Index m_;
  Cholesky cholesky_;
  LimitHold hold_;
  MatrixXd normal_;
  VectorXd gradient_, step_, normal_step_;
  double lambda_ = 0.0, nu_ = 0.0, scale_ = 1.0;
  bool stale_ = true;
};

// A direction with Armijo backtracking: BacktrackingMethod (line_search.py).
class BacktrackingStep : public Step
{
public:
  explicit BacktrackingStep(const StepContext & context)
  : context_(context), spec_(context.spec), m_(spec_.m), gradient_(VectorXd::Zero(m_)),
    direction_(VectorXd::Zero(m_)), step_(VectorXd::Zero(m_))
  {
  }

  void reset(const State &) override {stale_ = true;}

  bool propose(const State & state, VectorXd & trial) override
  {
    if (stale_) {
      stale_ = false;
      gradient_.noalias() = state.J.transpose() * state.e;
      direction(state, gradient_, direction_);
      step_length_ = 1.0;
      if (!direction_.allFinite()) {
        given_up_ = true;
        return false;
      }
      given_up_ = false;
      bound(direction_);
      if (context_.has_limits) {
        hold_limits(state);
        bound(direction_);
      }
    }
    if (given_up_ || step_length_ < spec_.constants.smallest_step) {
      return false;
    }
    trial = state.theta + step_length_ * direction_;
    context_.project(trial);
    step_ = trial - state.theta;
    return true;
  }

  bool accept(const State & state, const State & trial) override
  {
    double bound = state.energy + spec_.constants.armijo_c * gradient_.dot(step_);
    if (trial.energy <= bound && trial.energy < state.energy) {
      stale_ = true;
      return true;
    }
    step_length_ *= spec_.constants.backtrack_factor;
    return false;
  }

protected:
  // The direction d (m,) at state, given its gradient g = J^T e (m,).
  virtual void direction(const State & state, const VectorXd & gradient, VectorXd & d) = 0;
  // The direction with the joints `held` moving by held_step (their step onto the limit)
  // into d; false to keep the plain direction.
  virtual bool held_direction(
    const State &, const VectorXd &, const std::vector<Index> &, const VectorXd &, VectorXd &)
  {
    return false;
  }

  const StepContext & context_;
  const SearchSpec & spec_;
  Index m_;

private:
  // d scaled so that no joint moves by more than largest_step (BacktrackingMethod._bounded).
  void bound(VectorXd & d) const
  {
    const double largest = m_ > 0 ? d.cwiseAbs().maxCoeff() : 0.0;
    if (largest > spec_.constants.largest_step) {
      d *= spec_.constants.largest_step / largest;
    }
  }

  // Replace the direction by `held_direction` where theta + d leaves the limits.
  void hold_limits(const State & state)
  {
    const VectorXd & theta = state.theta;
    std::vector<Index> held;
    VectorXd held_step(m_);
    for (Index j = 0; j < m_; ++j) {
      double moved = theta[j] + direction_[j];
      double clamped = std::min(std::max(moved, spec_.lower[j]), spec_.upper[j]);
      if (clamped != moved) {
        held_step[static_cast<Index>(held.size())] = clamped - theta[j];
        held.push_back(j);
      }
    }
    if (held.empty()) {
      return;
    }
    VectorXd d(m_);
    if (held_direction(state, gradient_, held, held_step.head(held.size()), d) &&
      d.allFinite() && gradient_.dot(d) < 0.0)
    {
      direction_ = d;
    }
  }

  VectorXd gradient_, direction_, step_;
  double step_length_ = 1.0;
  bool stale_ = true, given_up_ = false;
};

// Gradient descent along -J^T e with alternating Barzilai-Borwein lengths and a
// nonmonotone Armijo test: JacobianTranspose (jacobian_transpose.py).
class JacobianTransposeStep : public Step
{
public:
  explicit JacobianTransposeStep(const StepContext & context)
  : context_(context), spec_(context.spec), m_(spec_.m), gradient_(VectorXd::Zero(m_)),
    previous_gradient_(VectorXd::Zero(m_)), previous_theta_(VectorXd::Zero(m_)),
    step_(VectorXd::Zero(m_)), moved_(VectorXd::Zero(spec_.n)), s_(VectorXd::Zero(m_)),
    y_(VectorXd::Zero(m_))
  {
  }

  void reset(const State & state) override
  {
    stale_ = true;
    has_previous_ = false;
    secants_ = 0;
    energies_.clear();
    energies_.push_back(state.energy);
  }

  bool propose(const State & state, VectorXd & trial) override
  {
    const StepConstants & c = spec_.constants;
    if (stale_) {
      stale_ = false;
      gradient_.noalias() = state.J.transpose() * state.e;
      alpha_ = length(state);
      step_length_ = 1.0;
      reference_ = *std::max_element(energies_.begin(), energies_.end());
      if (!(alpha_ > 0.0 && std::isfinite(alpha_))) {
        given_up_ = true;
        return false;
      }
      given_up_ = false;
    }
    if (given_up_ || step_length_ < c.smallest_step) {
      return false;
    }
    trial = state.theta - (step_length_ * alpha_) * gradient_;
    context_.project(trial);
    step_ = trial - state.theta;
    return true;
  }

  bool accept(const State & state, const State & trial) override
  {
    double bound = reference_ + spec_.constants.armijo_c * gradient_.dot(step_);
    if (trial.energy <= bound && std::isfinite(trial.energy)) {
      previous_theta_ = state.theta;
      previous_gradient_ = gradient_;
      has_previous_ = true;
      energies_.push_back(trial.energy);
      if (static_cast<long>(energies_.size()) > spec_.constants.memory) {
        energies_.pop_front();
      }
      stale_ = true;
      return true;
    }
    step_length_ *= spec_.constants.backtrack_factor;
    return false;
  }

private:
  // alpha at state for gradient_: Barzilai-Borwein, else the Cauchy step; 0 when g = 0.
  double length(const State & state)
  {
    const StepConstants & c = spec_.constants;
    double gradient_norm2 = gradient_.squaredNorm();
    if (gradient_norm2 == 0.0) {
      return 0.0;
    }
    double alpha = 0.0;
    if (has_previous_) {
      s_ = state.theta - previous_theta_;
      y_ = gradient_ - previous_gradient_;
      double curvature = s_.dot(y_);
      if (curvature > 0.0) {
        ++secants_;
        alpha = secants_ % 2 != 0 ? s_.squaredNorm() / curvature : curvature / y_.squaredNorm();
      }
    }
    if (!(alpha > 0.0)) {
      moved_.noalias() = state.J * gradient_;
      alpha = gradient_norm2 / (moved_.squaredNorm() + spec_.damping * gradient_norm2 + c.tiny);
    }
    return std::min(std::max(alpha, c.bb_floor), c.bb_ceiling);
  }

private:
  const StepContext & context_;
  const SearchSpec & spec_;
  Index m_;
  VectorXd gradient_, previous_gradient_, previous_theta_, step_, moved_, s_, y_;
  std::deque<double> energies_;
  double alpha_ = 0.0, step_length_ = 1.0, reference_ = 0.0;
  long secants_ = 0;  // secants with s^T y > 0 in this attempt: odd BB1, even BB2
  bool stale_ = true, has_previous_ = false, given_up_ = false;
};

// The pseudo-inverse step -J^+ e in a trust region (Powell's dogleg): GaussNewton
// (gauss_newton.py), step for step.
class GaussNewtonStep : public Step
{
public:
  explicit GaussNewtonStep(const StepContext & context)
  : context_(context), spec_(context.spec), m_(spec_.m),
    minimum_norm_(spec_.n, spec_.m, spec_.constants), gradient_(VectorXd::Zero(m_)),
    newton_(VectorXd::Zero(m_)), cauchy_(VectorXd::Zero(m_)), step_(VectorXd::Zero(m_))
  {
  }

  void reset(const State &) override
  {
    radius_ = spec_.constants.radius_initial;
    stale_ = true;
  }

  bool propose(const State & state, VectorXd & trial) override
  {
    const StepConstants & c = spec_.constants;
    if (stale_) {
      steps(state);
    }
    const double newton_norm = std::sqrt(newton_.dot(newton_));
    if (radius_ < c.radius_floor || !std::isfinite(newton_norm)) {
      return false;
    }
    if (newton_norm <= radius_) {
      trial = state.theta + newton_;
      length_ = newton_norm;
    } else {
      const double cauchy_norm = std::sqrt(cauchy_.dot(cauchy_));
      if (cauchy_norm >= radius_) {
        direction_ = cauchy_ * (radius_ / cauchy_norm);
      } else {
        between_ = newton_ - cauchy_;
        const double a = between_.dot(between_);
        const double b = 2.0 * cauchy_.dot(between_);
        const double rest = cauchy_norm * cauchy_norm - radius_ * radius_;
        const double tau = (-b + std::sqrt(b * b - 4.0 * a * rest)) / (2.0 * a);
        direction_ = cauchy_ + tau * between_;
      }
      length_ = std::sqrt(direction_.dot(direction_));
      trial = state.theta + direction_;
    }
    context_.project(trial);
    step_ = trial - state.theta;
    moved_.noalias() = state.J * step_;
    return true;
  }

  bool accept(const State & state, const State & trial) override
  {
    const StepConstants & c = spec_.constants;
    const double predicted = -(gradient_.dot(step_) + 0.5 * moved_.dot(moved_));
    const double actual = state.energy - trial.energy;
    const double rho = predicted > 0.0 ? actual / predicted :
      -std::numeric_limits<double>::infinity();
    if (rho < c.poor_ratio) {
      radius_ = c.radius_shrink * std::min(radius_, length_);
    } else if (rho > c.good_ratio) {
      radius_ = std::max(radius_, c.radius_growth * length_);
    }
    if (actual > 0.0 && rho > c.accept_ratio) {
      stale_ = true;
      return true;
    }
    return false;
  }

private:
  // g, the Gauss-Newton step -J^+ e and the Cauchy step -(|g|^2 / |J g|^2) g of state.
  void steps(const State & state)
  {
    gradient_.noalias() = state.J.transpose() * state.e;
    along_.noalias() = state.J * gradient_;
    const double curvature = along_.dot(along_);
    const double squared = gradient_.dot(gradient_);
    minimum_norm_.solve(state.J, state.e, newton_);
    newton_ = -newton_;
    cauchy_ = -(curvature > 0.0 ? squared / curvature : 0.0) * gradient_;
    stale_ = false;
  }

  const StepContext & context_;
  const SearchSpec & spec_;
  Index m_;
  MinimumNorm minimum_norm_;
  VectorXd gradient_, newton_, cauchy_, step_, direction_, between_, along_, moved_;
  double radius_ = 0.0, length_ = 0.0;
  bool stale_ = true;
};

// A fixed damping lambda: DampedLeastSquares (damped_least_squares.py).
class DampedLeastSquaresStep : public BacktrackingStep
{
public:
  explicit DampedLeastSquaresStep(const StepContext & context)
  : BacktrackingStep(context), cholesky_(m_), normal_(MatrixXd::Zero(m_, m_)),
    gradient_(VectorXd::Zero(m_)), solved_(VectorXd::Zero(m_))
  {
  }

protected:
  void direction(const State & state, const VectorXd &, VectorXd & d) override
  {
    normal_equations(state.J, state.e, normal_, gradient_);
    if (cholesky_.compute(normal_, spec_.damping * spec_.damping)) {
      cholesky_.solve(gradient_, solved_);
      d = -solved_;
    } else {
      least_squares_.solve(state.J, state.e, d);
      d = -d;
    }
  }

  // The direction with the held joints on their limit, the others re-solved
  // (DampedLeastSquares.held_direction).
  bool held_direction(
    const State & state, const VectorXd &, const std::vector<Index> & held,
    const VectorXd & held_step, VectorXd & d) override
  {
    std::vector<bool> is_held(m_, false);
    for (std::size_t i = 0; i < held.size(); ++i) {
      is_held[held[i]] = true;
      d[held[i]] = held_step[static_cast<Index>(i)];
    }
    std::vector<Index> free;
    for (Index j = 0; j < m_; ++j) {
      if (!is_held[j]) {
        free.push_back(j);
      }
    }
    if (free.empty()) {
      return true;
    }
    const MatrixXd & jacobian = state.J;
    VectorXd residual = state.e;
    for (std::size_t i = 0; i < held.size(); ++i) {
      residual += jacobian.col(held[i]) * held_step[static_cast<Index>(i)];
    }
    MatrixXd block(jacobian.rows(), static_cast<Index>(free.size()));
    for (std::size_t i = 0; i < free.size(); ++i) {
      block.col(static_cast<Index>(i)) = jacobian.col(free[i]);
    }
    VectorXd solved = free_step(block, residual);
    for (std::size_t i = 0; i < free.size(); ++i) {
      d[free[i]] = solved[static_cast<Index>(i)];
    }
    return true;
  }

private:
  // The damped step of the free joints for min |block d + residual|^2 + lambda^2 |d|^2.
  VectorXd free_step(const MatrixXd & block, const VectorXd & residual)
  {
    MatrixXd damped = block.transpose() * block;
    damped.diagonal().array() += spec_.damping * spec_.damping;
    VectorXd rhs = block.transpose() * residual;
    Cholesky cholesky(damped.rows());
    if (cholesky.compute(damped, 0.0)) {
      VectorXd solved(damped.rows());
      cholesky.solve(rhs, solved);
      return -solved;
    }
    VectorXd solved;
    least_squares_.solve(damped, -rhs, solved);
    return solved;
  }

  LeastSquares least_squares_;
  Cholesky cholesky_;
  MatrixXd normal_;
  VectorXd gradient_, solved_;
};

// The cross-product matrix [v]x of v (3,).
Eigen::Matrix3d skew(const Eigen::Vector3d & v)
{
  Eigen::Matrix3d cross;
  cross << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return cross;
}

// (c(t), c'(t)/t) of the inverse left Jacobian of SO(3) at angle t (second_order.py).
std::pair<double, double> c_and_derivative(double angle)
{
  if (angle < 0.1) {
    double t2 = angle * angle;
    return {1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0 + t2 * t2 * t2 / 1209600.0,
      1.0 / 360.0 + t2 / 7560.0 + t2 * t2 / 201600.0};
  }
  double half = 0.5 * angle;
  double cot = std::cos(half) / std::sin(half);
  double sine = std::sin(half);
  return {1.0 / (angle * angle) - cot / (2.0 * angle),
    -2.0 / std::pow(angle, 4) + cot / (2.0 * std::pow(angle, 3)) +
    1.0 / (4.0 * angle * angle * sine * sine)};
}

// Regularised Newton on the full Hessian: Newton (newton.py).
class NewtonStep : public Step
{
public:
  explicit NewtonStep(const StepContext & context)
  : context_(context), spec_(context.spec), m_(spec_.m), cholesky_(m_), hold_(context),
    hessian_(MatrixXd::Zero(m_, m_)), gradient_(VectorXd::Zero(m_)), step_(VectorXd::Zero(m_)),
    term_(MatrixXd::Zero(m_, m_)), lower_(MatrixXd::Zero(m_, m_)),
    upper_(MatrixXd::Zero(m_, m_)), left_angular_(3, m_), contracted_left_(3, m_),
    position_cross_(3, m_), both_cross_(3, m_), u_(VectorXd::Zero(6 * spec_.k))
  {
    for (Index r = 0; r < spec_.n; ++r) {  // W of u = W raw: the squares of the row scales
      weights_.push_back({spec_.rows[r], spec_.row_scale[r] * spec_.row_scale[r]});
    }
  }

  bool second_order() const override {return true;}

  void reset(const State &) override
  {
    shift_ = spec_.damping;
    stale_ = true;
  }

  bool propose(const State & state, VectorXd & trial) override
  {
    const StepConstants & c = spec_.constants;
    if (stale_) {
      hessian_of(state);
      stale_ = false;
    }
    if (!(gradient_.array() != 0.0).any()) {
      return false;
    }
    while (shift_ <= c.shift_ceiling) {
      if (cholesky_.compute(hessian_, shift_)) {
        cholesky_.solve(gradient_, step_);
        step_ = -step_;
        if (step_.allFinite() && gradient_.dot(step_) < 0.0) {
          trial = state.theta + step_;
          hold_.apply(cholesky_, hessian_, shift_, scale_, gradient_, state.theta, trial);
          context_.project(trial);
          return true;
        }
      }
      shift_ = std::max(c.shift_up * shift_, floor_);
    }
    return false;
  }

  bool accept(const State & state, const State & trial) override
  {
    if (trial.energy < state.energy) {
      shift_ /= spec_.constants.shift_down;
      stale_ = true;
      return true;
    }
    shift_ = std::max(spec_.constants.shift_up * shift_, floor_);
    return false;
  }

private:
  // H = J^T J + S and g = J^T e of state, S = sum_i u_i grad^2 raw_i (second_order.py).
  void hessian_of(const State & state)
  {
    normal_equations(state.J, state.e, hessian_, gradient_);
    u_.setZero();
    for (const auto & weight : weights_) {
      u_[weight.first] = weight.second * state.raw[weight.first];
    }
    term_.setZero();
    for (Index t = 0; t < spec_.k; ++t) {
      add_target_term(state, t);
    }
    hessian_ += 0.5 * (term_ + term_.transpose());
    scale_ = 1.0 + hessian_.diagonal().cwiseAbs().maxCoeff();
    floor_ = spec_.constants.shift_floor * scale_;
  }

  // Target t's part of S into term_ (unsymmetrised), from its geometric Jacobian: with
  // v_j, w_j the linear and angular parts of column j, d col_j / d theta_l is
  // [w_l x v_j; w_l x w_j] for l <= j and [w_j x v_l; 0] for l > j. Contracted with u_p and
  // the turned u_r = L^T u_r: w_l . (v_j x u_p + w_j x L^T u_r) for l <= j (the lower
  // triangle of A^T W, A's columns those crosses) and w_j . (v_l x u_p) for l > j (the
  // upper triangle of W^T B, B's columns v_l x u_p): two (m, 3) (3, m) products.
  void add_target_term(const State & state, Index t)
  {
    auto linear = state.geometric.middleRows<3>(6 * t);
    auto angular = state.geometric.middleRows<3>(6 * t + 3);
    Eigen::Vector3d up = u_.segment<3>(6 * t);
    bool rotation = spec_.has_rotation[t] != 0.0;
    Eigen::Vector3d ur = u_.segment<3>(6 * t + 3);
    Eigen::Vector3d turned = Eigen::Vector3d::Zero();  // L^T u_r
    if (rotation) {
      Eigen::Matrix3d inverse_left = state.jlog.middleRows<3>(3 * t).transpose();
      turned = inverse_left.transpose() * ur;
      Eigen::Vector3d r = state.raw.segment<3>(6 * t + 3);
      std::pair<double, double> cd = c_and_derivative(r.norm());
      Eigen::Matrix3d cross = skew(r), cross2 = cross * cross;
      Eigen::Matrix3d contracted;  // [b, c] = sum_a u_a dL[a, b, c]
      for (int axis = 0; axis < 3; ++axis) {
        Eigen::Matrix3d unit = skew(Eigen::Vector3d::Unit(axis));
        Eigen::Matrix3d derivative = -0.5 * unit + cd.second * r[axis] * cross2 +
          cd.first * (unit * cross + cross * unit);
        contracted.col(axis) = derivative.transpose() * ur;
      }
      left_angular_.noalias() = inverse_left * angular;
      contracted_left_.noalias() = contracted * left_angular_;
      term_.noalias() += angular.transpose() * contracted_left_;
    }
    for (Index j = 0; j < m_; ++j) {
      Eigen::Vector3d position = linear.col(j).cross(up);
      position_cross_.col(j) = position;
      both_cross_.col(j) = rotation ? Eigen::Vector3d(position + angular.col(j).cross(turned)) :
        position;
    }
    lower_.noalias() = both_cross_.transpose() * angular;
    upper_.noalias() = angular.transpose() * position_cross_;
    for (Index l = 0; l < m_; ++l) {
      for (Index j = 0; j < m_; ++j) {
        term_(j, l) += l <= j ? lower_(j, l) : upper_(j, l);
      }
    }
  }

  const StepContext & context_;
  const SearchSpec & spec_;
  Index m_;
  Cholesky cholesky_;
  LimitHold hold_;
  MatrixXd hessian_;
  VectorXd gradient_, step_;
  MatrixXd term_, lower_, upper_;
  Eigen::Matrix<double, 3, Eigen::Dynamic> left_angular_, contracted_left_, position_cross_,
    both_cross_;
  VectorXd u_;
  std::vector<std::pair<Index, double>> weights_;
  double shift_ = 0.0, floor_ = 0.0, scale_ = 1.0;
  bool stale_ = true;
};

}  // namespace

void StepContext::project(VectorXd & theta) const
{
  theta = theta.cwiseMin(spec.upper).cwiseMax(spec.lower);
}

std::unique_ptr<Step> make_step(const StepContext & context)
{
  const std::string & method = context.spec.method;
  if (method == kMethods[0]) {
    return std::make_unique<JacobianTransposeStep>(context);
  }
  if (method == kMethods[1]) {
    return std::make_unique<GaussNewtonStep>(context);
  }
  if (method == kMethods[2]) {
    return std::make_unique<DampedLeastSquaresStep>(context);
  }
  if (method == kMethods[3]) {
    return std::make_unique<LevenbergMarquardtStep>(context);
  }
  if (method == kMethods[4]) {
    return std::make_unique<NewtonStep>(context);
  }
  throw std::invalid_argument("no compiled step for method " + method);
}

Search::Search(const pinocchio::Model & model, SearchSpec spec)
: spec_(std::move(spec)), model_(model), data_(model_), check_data_(model_),
  context_{spec_, false}
{
  const Index m = spec_.m, k = spec_.k, n = spec_.n;
  if (model_.nv != m) {
    throw std::invalid_argument("the model's nv differs from m");
  }
  for (pinocchio::FrameIndex id : spec_.frame_ids) {
    if (id >= static_cast<pinocchio::FrameIndex>(model_.nframes)) {
      throw std::invalid_argument("frame id out of range");
    }
  }
  if (static_cast<Index>(spec_.frame_ids.size()) != k) {
    throw std::invalid_argument("frame_ids must have k values");
  }
  if (static_cast<Index>(spec_.q_index.size()) != m ||
    static_cast<Index>(spec_.continuous.size()) != m)
  {
    throw std::invalid_argument("q_index and continuous must have m values");
  }
  if (static_cast<Index>(spec_.rows.size()) != n || (spec_.unit_weights && n != 6 * k)) {
    throw std::invalid_argument("rows must have n values (6 k with unit weights)");
  }
  for (Index j = 0; j < m; ++j) {
    if (spec_.continuous[j]) {
      cont_theta_.push_back(j);
      cont_q_.push_back(spec_.q_index[j]);
    } else {
      scalar_theta_.push_back(j);
      scalar_q_.push_back(spec_.q_index[j]);
    }
  }
  context_.has_limits = (spec_.lower.array().isFinite() || spec_.upper.array().isFinite()).any();
  const Eigen::Matrix4d & h = spec_.world_in_base;
  world_in_base_ = pinocchio::SE3(h.topLeftCorner<3, 3>(), h.topRightCorner<3, 1>());
  norm_tolerance2_ = spec_.norm_tolerance.cwiseProduct(spec_.norm_tolerance);
  if (spec_.has_rest_posture && spec_.rest_posture.size() != m) {
    throw std::invalid_argument("rest_posture must have one value per joint");
  }
  rest_sqrt_ = std::sqrt(spec_.rest_weight);
  step_ = make_step(context_);
  second_order_ = step_->second_order();
  positions_.assign(k, Eigen::Vector3d::Zero());
  rotations_t_.assign(k, Eigen::Matrix3d::Identity());
  q_ = VectorXd::Zero(model_.nq);
  frame_jacobian_ = MatrixXd::Zero(6, m);
  stacked_ = MatrixXd::Zero(6 * k, m);
  for (State * state : {&current_, &trial_}) {
    state->theta = VectorXd::Zero(m);
    state->raw = VectorXd::Zero(6 * k);
    state->e = VectorXd::Zero(n);
    state->J = MatrixXd::Zero(n, m);
    if (second_order_) {
      state->geometric = MatrixXd::Zero(6 * k, m);
      state->jlog = MatrixXd::Zero(3 * k, 3);
    }
  }
  check_q_ = VectorXd::Zero(model_.nq);
  check_raw_ = VectorXd::Zero(6 * k);
  seed_ = VectorXd::Zero(m);
  candidate_ = VectorXd::Zero(m);
  solution_ = VectorXd::Zero(m);
  solution_raw_ = VectorXd::Zero(6 * k);
  best_ = VectorXd::Zero(m);
}

Search::~Search() = default;

void Search::to_q(const VectorXd & theta, VectorXd & q) const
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

void Search::kinematics(const VectorXd & theta, VectorXd & raw, MatrixXd & stacked)
{
  const Index k = spec_.k, m = spec_.m;
  to_q(theta, q_);
  pinocchio::computeJointJacobians(model_, data_, q_);
  for (Index t = 0; t < k; ++t) {
    pinocchio::SE3 placement = pinocchio::updateFramePlacement(
      model_, data_, spec_.frame_ids[t]);
    if (k > 1) {  // the columns a frame's joints leave unwritten stay zero
      frame_jacobian_.setZero();
    }
    pinocchio::getFrameJacobian(
      model_, data_, spec_.frame_ids[t], pinocchio::LOCAL_WORLD_ALIGNED, frame_jacobian_);
    if (spec_.has_world_in_base) {
      placement = world_in_base_.act(placement);
      const Eigen::Matrix3d & rotation = world_in_base_.rotation();
      frame_jacobian_.topRows<3>() = (rotation * frame_jacobian_.topRows<3>()).eval();
      frame_jacobian_.bottomRows<3>() = (rotation * frame_jacobian_.bottomRows<3>()).eval();
    }
    if (geometric_ != nullptr) {
      geometric_->middleRows<6>(6 * t) = frame_jacobian_;
    }
    raw.segment<3>(6 * t) = placement.translation() - positions_[t];
    auto block = stacked.middleRows<6>(6 * t);
    block.topRows<3>() = frame_jacobian_.topRows<3>();
    if (spec_.has_rotation[t] != 0.0) {
      Eigen::Matrix3d rotation_error = placement.rotation() * rotations_t_[t];
      // log3 through the error's quaternion: the vector of the matrix log3 (Python's) to
      // rounding, for one atan2 where the branch-free matrix log3 evaluates its near-pi
      // branches every call (about 10% of a solve); `verify` keeps the matrix log3
      double angle;
      Eigen::Vector3d log = pinocchio::quaternion::log3(Eigen::Quaterniond(rotation_error), angle);
      raw.segment<3>(6 * t + 3) = log;
      Eigen::Matrix3d jlog;
      pinocchio::Jlog3(angle, log, jlog);  // from log3's angle: no second log3
      if (jlog_ != nullptr) {
        jlog_->middleRows<3>(3 * t) = jlog;
      }
      block.bottomRows<3>().noalias() = jlog.transpose() * frame_jacobian_.bottomRows<3>();
    } else {
      raw.segment<3>(6 * t + 3).setZero();
      block.bottomRows<3>() = frame_jacobian_.bottomRows<3>();
    }
    if (k > 1) {
      for (Index j = 0; j < m; ++j) {
        if (spec_.supports(t, j) == 0.0) {
          block.col(j).setZero();
        }
      }
    }
  }
}

void Search::evaluate(State & state)
{
  const Index n = spec_.n, m = spec_.m;
  const Index rows = rest_active_ ? n + m : n;
  if (state.J.rows() != rows) {  // the rest pull's rows come or go: twice an attempt
    state.J.resize(rows, m);
    state.e.resize(rows);
    if (rest_active_) {  // Search.evaluate's pull rows of J, sqrt(r) I, kept from here on
      state.J.bottomRows(m).setZero();
      state.J.bottomRows(m).diagonal().setConstant(rest_sqrt_);
    }
  }
  if (second_order_) {
    geometric_ = &state.geometric;
    jlog_ = &state.jlog;
  }
  if (spec_.unit_weights) {  // J's first 6k rows
    kinematics(state.theta, state.raw, state.J);
    state.e.head(n) = state.raw;
  } else {
    kinematics(state.theta, state.raw, stacked_);
    for (Index r = 0; r < n; ++r) {
      state.e[r] = state.raw[spec_.rows[r]] * spec_.row_scale[r];
      state.J.row(r) = stacked_.row(spec_.rows[r]) * spec_.row_scale[r];
    }
  }
  geometric_ = nullptr;
  jlog_ = nullptr;
  state.task_energy = 0.5 * state.e.head(n).squaredNorm();
  state.energy = state.task_energy;
  if (rest_active_) {  // Search.evaluate's pull rows of e, sqrt(r) (theta - rest)
    auto pull = state.e.tail(m);
    pull = rest_sqrt_ * (state.theta - rest_posture_);
    state.energy += 0.5 * pull.squaredNorm();
  }
}

bool Search::meets(const VectorXd & raw, Index t, double & position2, double & rotation2) const
{
  bool within = true;
  position2 = rotation2 = 0.0;
  for (Index i = 0; i < 6; ++i) {
    double masked = raw[6 * t + i] * spec_.mask[6 * t + i];
    within = within && std::abs(masked) <= spec_.axis_tolerance[6 * t + i];
    (i < 3 ? position2 : rotation2) += masked * masked;
  }
  return within && position2 <= norm_tolerance2_[2 * t] &&
         rotation2 <= norm_tolerance2_[2 * t + 1];
}

bool Search::converged(const VectorXd & raw) const
{
  double position2, rotation2;
  for (Index t = 0; t < spec_.k; ++t) {
    if (!meets(raw, t, position2, rotation2)) {
      return false;
    }
  }
  return true;
}

std::pair<bool, bool> Search::attempt(Clock::time_point deadline, long & iterations)
{
  rest_active_ = spec_.rest_weight > 0.0;
  evaluate(current_);
  step_->reset(current_);
  iterations = 0;
  double window_energy = current_.energy;
  while (true) {
    if (converged(current_.raw)) {
      return {true, false};
    }
    if (iterations >= spec_.max_iterations) {
      return {false, false};
    }
    if (iterations % kClockEvery == 0) {
      Clock::time_point now = Clock::now();
      if (now >= deadline) {
        return {false, true};
      }
      if (long_search_ != nullptr && now >= long_after_) {
        long_search_->started();
        long_search_ = nullptr;
      }
    }
    bool stalled = !step_->propose(current_, trial_.theta);
    if (!stalled) {
      ++iterations;
      evaluate(trial_);
      if (step_->accept(current_, trial_)) {
        std::swap(current_, trial_);
      }
      if (iterations % spec_.stall_window == 0) {
        stalled = current_.energy > spec_.stall_ratio * window_energy;
        window_energy = current_.energy;
      }
    }
    if (stalled) {  // the step gave up or the attempt stalled: drop the pull, else end
      if (!rest_active_) {
        return {false, false};
      }
      rest_active_ = false;
      evaluate(current_);
      step_->reset(current_);
      window_energy = current_.energy;
    }
  }
}

// Continuous joints of theta (m,) moved within pi of the seed, as Search.unwrap does it
// (Python's float modulo: the remainder takes the divisor's sign).
void Search::unwrap(VectorXd & theta) const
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

std::tuple<bool, double, double> Search::verify(const VectorXd & theta, VectorXd & raw)
{
  bool success = true;
  for (Index j = 0; j < spec_.m; ++j) {
    success = success && spec_.lower[j] <= theta[j] && theta[j] <= spec_.upper[j];
  }
  to_q(theta, check_q_);
  pinocchio::forwardKinematics(model_, check_data_, check_q_);
  double position_error = 0.0, orientation_error = 0.0;
  for (Index t = 0; t < spec_.k; ++t) {
    pinocchio::SE3 placement = pinocchio::updateFramePlacement(
      model_, check_data_, spec_.frame_ids[t]);
    if (spec_.has_world_in_base) {
      placement = world_in_base_.act(placement);
    }
    raw.segment<3>(6 * t) = placement.translation() - positions_[t];
    raw.segment<3>(6 * t + 3) = pinocchio::log3((placement.rotation() * rotations_t_[t]).eval());
    double position2, rotation2;
    success = meets(raw, t, position2, rotation2) && success;
    position_error = std::max(position_error, std::sqrt(position2));
    orientation_error = std::max(orientation_error, std::sqrt(rotation2));
  }
  return {success, position_error, orientation_error};
}

bool Search::keep_solution(const VectorXd & theta)
{
  candidate_ = theta;
  unwrap(candidate_);
  std::tuple<bool, double, double> checked = verify(candidate_, check_raw_);
  if (!std::get<0>(checked)) {
    return false;
  }
  double distance = (candidate_ - seed_).norm();
  if (!found_ || (spec_.closest && distance < solution_distance_)) {
    found_ = true;
    solution_ = candidate_;
    solution_raw_ = check_raw_;
    solution_checked_ = checked;
    solution_distance_ = distance;
  }
  return !spec_.closest;
}

namespace
{

Clock::time_point deadline_after(Clock::time_point now, double remaining)
{
  return now + std::chrono::duration_cast<Clock::duration>(
    std::chrono::duration<double>(std::min(remaining, 1e9)));
}

}  // namespace

SearchOutcome Search::search(
  const double * poses, const double * seed, const double * starts, Index size,
  long attempts, double remaining, double * theta, double * errors, LongSearch * long_search,
  Clock::duration hold)
{
  if (!Eigen::Map<const VectorXd>(seed, spec_.m).allFinite()) {
    throw std::invalid_argument("seed must be finite");
  }
  Clock::time_point now = Clock::now();
  aim(poses, seed, attempts);
  long_search_ = long_search;
  long_after_ = now + hold;
  SearchOutcome outcome = attempts_from(
    starts, size, true, deadline_after(now, remaining), theta, errors);
  long_search_ = nullptr;
  return outcome;
}

SearchOutcome Search::resume(
  const double * starts, Index size, double remaining, double * theta, double * errors,
  LongSearch * long_search)
{
  if (started_ == 0 || searched_) {
    throw std::invalid_argument("resume needs a search that is not complete");
  }
  Clock::time_point now = Clock::now();
  long_search_ = long_search;  // a resumed search is past its first millisecond
  long_after_ = now;
  SearchOutcome outcome = attempts_from(
    starts, size, false, deadline_after(now, remaining), theta, errors);
  long_search_ = nullptr;
  return outcome;
}

SearchOutcome Search::attempts_from(
  const double * starts, Index size, bool from_seed, Clock::time_point deadline,
  double * theta, double * errors)
{
  SearchOutcome outcome;
  bool done = false;
  const Index m = spec_.m;
  for (Index a = from_seed ? -1 : 0; a < size && started_ < attempts_; ++a) {
    if (a >= 0 && Clock::now() >= deadline) {
      outcome.timed_out = true;
      break;
    }
    ++started_;
    if (a < 0) {
      current_.theta = seed_;
    } else {
      current_.theta = Eigen::Map<const VectorXd>(starts + a * m, m);
    }
    long attempt_iterations = 0;
    std::pair<bool, bool> ended = attempt(deadline, attempt_iterations);
    iterations_ += attempt_iterations;
    if (!has_best_ || current_.task_energy < best_energy_) {
      has_best_ = true;
      best_energy_ = current_.task_energy;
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
  } else {
    outcome.position_error = std::numeric_limits<double>::quiet_NaN();
    outcome.orientation_error = std::numeric_limits<double>::quiet_NaN();
  }
  outcome.attempts_started = started_;
  outcome.iterations = iterations_;
  outcome.found = found_;
  return outcome;
}

void Search::aim(const double * poses, const double * seed, long attempts)
{
  for (Index t = 0; t < spec_.k; ++t) {
    Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>> pose(poses + 16 * t);
    positions_[t] = pose.topRightCorner<3, 1>();
    rotations_t_[t] = pose.topLeftCorner<3, 3>().transpose();
  }
  seed_ = Eigen::Map<const VectorXd>(seed, spec_.m).cwiseMax(spec_.lower).cwiseMin(spec_.upper);
  rest_posture_ = spec_.has_rest_posture ? spec_.rest_posture : seed_;
  attempts_ = attempts;
  started_ = 0;
  iterations_ = 0;
  found_ = false;
  has_best_ = false;
  searched_ = false;
  solution_distance_ = std::numeric_limits<double>::infinity();
}

std::tuple<bool, double, double> Search::finish(double * theta, double * errors)
{
  const Index m = spec_.m, k = spec_.k;
  if (found_) {
    Eigen::Map<VectorXd>(theta, m) = solution_;
    Eigen::Map<VectorXd>(errors, 6 * k) = solution_raw_;
    return solution_checked_;
  }
  candidate_ = best_;
  unwrap(candidate_);
  std::tuple<bool, double, double> checked = verify(candidate_, check_raw_);
  Eigen::Map<VectorXd>(theta, m) = candidate_;
  Eigen::Map<VectorXd>(errors, 6 * k) = check_raw_;
  return checked;
}

void Search::frame_kinematics(
  const VectorXd & q, pinocchio::FrameIndex frame, Eigen::Matrix4d & placement,
  MatrixXd & jacobian)
{
  if (frame >= static_cast<pinocchio::FrameIndex>(model_.nframes)) {
    throw std::invalid_argument("frame id out of range");
  }
  pinocchio::computeJointJacobians(model_, data_, q);
  placement = pinocchio::updateFramePlacement(model_, data_, frame).toHomogeneousMatrix();
  jacobian = MatrixXd::Zero(6, spec_.m);
  pinocchio::getFrameJacobian(model_, data_, frame, pinocchio::LOCAL_WORLD_ALIGNED, jacobian);
}

}  // namespace compiled
}  // namespace ik_service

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

// The compiled search: one search loop over the step rules of the five iterative methods.
//
// A second implementation of the reference search, ik_service/solvers/search.py, with the
// steps of ik_service/solvers/{jacobian_transpose,gauss_newton,damped_least_squares,
// levenberg_marquardt,newton}.py (no rest-posture pull). Plain C++ over Pinocchio and
// Eigen: no Python here. src/compiled_search_bindings.cpp fills a `SearchSpec` from the
// Python `CompiledSearchSpec` (ik_service/solvers/compiled.py) and runs `Search` for it.
//
// The loop (`Search`) owns the attempts from the seed and the restart rows, the clamping
// to the limits, the stall rule, the timeout, the unwrapping of continuous joints and the
// verification by a fresh FK on a Pinocchio Data of its own; a `Step` owns only the step:
// reset at the start of an attempt, propose a trial theta, accept or reject the evaluated
// trial. Every constant of a step (the hold penalty, the lambda bounds and factors, the
// Armijo constant, the stall window) comes from the spec, which reads them from the Python
// step classes: none is written here.

#ifndef IK_SERVICE_COMPILED_SEARCH_HPP_
#define IK_SERVICE_COMPILED_SEARCH_HPP_

#include <pinocchio/multibody.hpp>
#include <pinocchio/spatial.hpp>

#include <Eigen/Core>

#include <chrono>
#include <memory>
#include <string>
#include <tuple>
#include <vector>

namespace ik_service
{
namespace compiled
{

using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;
using RowMatrixXd = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Clock = std::chrono::steady_clock;

// The constants of the step rules, each one the value of a Python step class attribute
// (CompiledSearchSpec.of names which): levenberg_marquardt.py, line_search.py, newton.py,
// jacobian_transpose.py, gauss_newton.py.
struct StepConstants
{
  double hold_penalty = 0.0;  // held joints' diagonal penalty, times the step's scale
  double lambda_floor = 0.0;  // LM: lambda >= lambda_floor (1 + max diag J^T J)
  double lambda_ceiling = 0.0;  // LM: the attempt gives up once lambda > this
  double lambda_least_factor = 0.0;  // LM: lambda shrinks at most by this factor (1/3)
  double lambda_failed_factor = 0.0;  // LM: lambda's factor when the factorisation fails
  double nu_initial = 0.0;  // LM: nu at the start and after an accepted step
  double nu_growth = 0.0;  // LM: nu's factor after a rejected step
  double armijo_c = 0.0;  // backtracking: sufficient-decrease constant
  double smallest_step = 0.0;  // backtracking: the attempt gives up below this length
  double backtrack_factor = 0.0;  // backtracking: the length's factor on a rejection
  double gram_rcond = 0.0;  // gauss_newton: the Gram matrix's pivot test (else the SVD)
  double radius_initial = 0.0;  // gauss_newton: the trust radius at an attempt's start
  double radius_floor = 0.0;  // gauss_newton: the attempt gives up below this radius
  double radius_shrink = 0.0;  // gauss_newton: the radius' factor after a poor step
  double radius_growth = 0.0;  // gauss_newton: the radius >= this times a good step's length
  double poor_ratio = 0.0;  // gauss_newton: gain ratios below this shrink the radius
  double good_ratio = 0.0;  // gauss_newton: gain ratios above this grow it
  double accept_ratio = 0.0;  // gauss_newton: a trial is accepted above this gain ratio
  double largest_step = 0.0;  // backtracking: no joint's step beyond this [rad | m]
  double shift_floor = 0.0;  // newton: r >= shift_floor (1 + max |diag H|) once raised
  double shift_ceiling = 0.0;  // newton: the attempt gives up once r > this
  double shift_up = 0.0;  // newton: r's factor on a rejected or non-descending step
  double shift_down = 0.0;  // newton: r's divisor on an accepted step
  long memory = 0;  // jacobian_transpose: energies of the nonmonotone acceptance
  double bb_floor = 0.0;  // jacobian_transpose: the bounds of the step length
  double bb_ceiling = 0.0;
  double tiny = 0.0;  // jacobian_transpose: keeps the Cauchy length's denominator positive
};

// Everything a search needs, as plain values: CompiledSearchSpec's fields (compiled.py),
// with the same names, shapes and units.
struct SearchSpec
{
  Index m = 0, k = 0, n = 0;  // joints, targets, weighted rows
  std::vector<pinocchio::FrameIndex> frame_ids;  // (k,) the targets' tip frames
  std::vector<Index> q_index;  // (m,) each joint's first index in Pinocchio's q
  std::vector<bool> continuous;  // (m,) the joint is (cos, sin) in q
  VectorXd lower, upper;  // (m,) [rad | m], +-inf where unbounded
  bool has_world_in_base = false;
  Eigen::Matrix4d world_in_base = Eigen::Matrix4d::Identity();  // homogeneous
  RowMatrixXd supports;  // (k, m) 1 where a joint moves target t's tip
  std::vector<double> has_rotation;  // (k,) 1 where target t has a rotation weight
  bool unit_weights = true;
  std::vector<Index> rows;  // (n,) weighted rows of the stacked (6k,) error
  VectorXd row_scale;  // (n,) their square-root weights
  VectorXd mask, axis_tolerance;  // (6k,) the Criterion's
  VectorXd norm_tolerance;  // (2k,) [m, rad] per target
  std::string method;  // one of kMethods
  double damping = 0.0;
  long max_iterations = 0, stall_window = 1;
  double stall_ratio = 1.0;
  bool closest = false;  // solution_choice 'closest'
  // the rest pull 1/2 rest_weight |theta - rest_posture|^2 while an attempt has it (0: none);
  // rest_posture (m,) [rad | m] where has_rest_posture, else the clamped seed
  double rest_weight = 0.0;
  bool has_rest_posture = false;
  VectorXd rest_posture;
  StepConstants constants;
};

// The methods a Step exists for, by their registry names (ik_service/solvers/registry.py).
extern const char * const kMethods[5];

// Why the search gave its answer, and the verification of the theta it returned.
struct SearchOutcome
{
  long attempts_started = 0;  // the seed's attempt included
  long iterations = 0;  // trial evaluations over every attempt
  bool timed_out = false;  // the deadline stopped the search
  bool complete = false;  // ended, or every attempt allowed ran: the theta is written
  bool found = false;  // a verified solution was kept (else the theta is the best effort)
  bool success = false;  // the theta's verification (meaningful once complete)
  double position_error = 0.0;  // [m]
  double orientation_error = 0.0;  // [rad]
};

// One evaluated configuration: theta (m,), raw stacked error (6k,), weighted residual e
// (n,) and its Jacobian J (n, m), each with the rest pull's m rows below while it is on
// (n + m rows); energy 1/2 |e|^2 and task_energy, the targets' part of it; for a
// second-order step also the tips' geometric Jacobians (6k, m, base axes) and each
// target's Jlog3 (3k, 3).
struct State
{
  VectorXd theta, raw, e;
  MatrixXd J, geometric, jlog;
  double energy = 0.0, task_energy = 0.0;
};

// What a Step sees of its search: sizes, limits and the constants.
struct StepContext
{
  const SearchSpec & spec;
  bool has_limits;
  // theta (m,) clamped to the limits, in place (Step.project).
  void project(VectorXd & theta) const;
};

// The rule of one method: what one iteration proposes, and whether the search keeps it.
class Step
{
public:
  virtual ~Step() = default;
  // Start an attempt at state.
  virtual void reset(const State & state) = 0;
  // The trial theta (m,) within the limits from state into trial; false to give up.
  virtual bool propose(const State & state, VectorXd & trial) = 0;
  // Whether trial replaces state (adapting the step).
  virtual bool accept(const State & state, const State & trial) = 0;
  // Whether the step needs State's geometric Jacobians and Jlog3 (a second-order step).
  virtual bool second_order() const {return false;}
};

// The Step of spec.method; std::invalid_argument for another name.
std::unique_ptr<Step> make_step(const StepContext & context);

// What the loop calls once a search has run past its first millisecond (the bindings
// let other Python threads run from then on).
class LongSearch
{
public:
  virtual ~LongSearch() = default;
  virtual void started() = 0;
};

// The compiled search of one problem: Search.run with the step of spec.method.
class Search
{
public:
  // model: the reduced model (copied); spec: its problem, options and step constants.
  Search(const pinocchio::Model & model, SearchSpec spec);
  ~Search();
  Search(const Search &) = delete;
  Search & operator=(const Search &) = delete;

  const SearchSpec & spec() const {return spec_;}

  // Aim at poses (16 k row-major values, target_in_base), then run attempts from seed (m,)
  // and the `size` rows of starts (m each), at most `attempts` in all, until a verified
  // solution ends it (the first, or with 'closest' none does), the starts run out or the
  // deadline (remaining [s] from now) passes; the seed is clamped to the limits. Once
  // complete, the theta to return into theta (m,) (the verified solution, else the
  // unwrapped best effort) and its verification's raw error twists into errors (6k,).
  // long_search (or null) is told when the search passes its first `hold` of time.
  SearchOutcome search(
    const double * poses, const double * seed, const double * starts, Index size,
    long attempts, double remaining, double * theta, double * errors,
    LongSearch * long_search, Clock::duration hold);
  // Go on with a search that is not complete, from more starts; as `search`.
  // std::invalid_argument without one.
  SearchOutcome resume(
    const double * starts, Index size, double remaining, double * theta, double * errors,
    LongSearch * long_search);

  // result.py's `verify` of theta (m,): the raw error twists (6k,) into raw; returns
  // (success, position error [m], orientation error [rad]).
  std::tuple<bool, double, double> verify(const VectorXd & theta, VectorXd & raw);
  // The stacked raw error (6k,) and stacked Jacobian (6k, m) of theta (m,).
  void kinematics(const VectorXd & theta, VectorXd & raw, MatrixXd & stacked);
  // A frame's placement (4, 4) and LOCAL_WORLD_ALIGNED Jacobian (6, m) at Pinocchio's q.
  void frame_kinematics(
    const VectorXd & q, pinocchio::FrameIndex frame, Eigen::Matrix4d & placement,
    MatrixXd & jacobian);

private:
  void aim(const double * poses, const double * seed, long attempts);
  SearchOutcome attempts_from(
    const double * starts, Index size, bool from_seed, Clock::time_point deadline,
    double * theta, double * errors);
  std::pair<bool, bool> attempt(Clock::time_point deadline, long & iterations);
  void evaluate(State & state);
  // The tolerance rule (result.py's Criterion.met) on target t of the raw stacked error
  // (6k,): every masked axis within its axis tolerance and the squared masked norms
  // (written to position2 [m^2] and rotation2 [rad^2]) within the squared norm tolerances.
  bool meets(const VectorXd & raw, Index t, double & position2, double & rotation2) const;
  // Whether every target meets the rule.
  bool converged(const VectorXd & raw) const;
  void to_q(const VectorXd & theta, VectorXd & q) const;
  void unwrap(VectorXd & theta) const;
  bool keep_solution(const VectorXd & theta);
  std::tuple<bool, double, double> finish(double * theta, double * errors);

  SearchSpec spec_;
  pinocchio::Model model_;
  pinocchio::Data data_, check_data_;
  StepContext context_;
  std::unique_ptr<Step> step_;
  bool second_order_ = false;
  std::vector<Index> scalar_theta_, scalar_q_, cont_theta_, cont_q_;
  VectorXd norm_tolerance2_;
  pinocchio::SE3 world_in_base_;
  std::vector<Eigen::Vector3d> positions_;
  std::vector<Eigen::Matrix3d> rotations_t_;
  bool rest_active_ = false;  // the attempt still has the rest pull
  double rest_sqrt_ = 0.0;  // sqrt(rest_weight)
  VectorXd rest_posture_;
  VectorXd q_;
  MatrixXd frame_jacobian_, stacked_;
  State current_, trial_;
  VectorXd check_q_, check_raw_, seed_, candidate_, solution_, solution_raw_, best_;
  std::tuple<bool, double, double> solution_checked_{false, 0.0, 0.0};
  double solution_distance_ = 0.0, best_energy_ = 0.0;
  bool found_ = false, has_best_ = false, searched_ = false;
  long attempts_ = 0, started_ = 0, iterations_ = 0;
  MatrixXd * geometric_ = nullptr, * jlog_ = nullptr;  // evaluate's state, second order
  LongSearch * long_search_ = nullptr;
  Clock::time_point long_after_;
};

}  // namespace compiled
}  // namespace ik_service

#endif  // IK_SERVICE_COMPILED_SEARCH_HPP_

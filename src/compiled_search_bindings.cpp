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

// ik_service.solvers._compiled: the Python bindings of the compiled search
// (compiled_search.hpp), used through ik_service/solvers/compiled.py.
//
// Only this file touches Python: it fills a plain `SearchSpec` from a CompiledSearchSpec
// (read by field name), checks the buffers that cross the boundary (C-contiguous float64),
// holds a search's lock, and handles the GIL: a search holds it for its first millisecond
// (kGilHold) and releases it after that; a batch worker (`search_many`) releases it
// throughout.

#include <Python.h>

#include <boost/python.hpp>

#include "compiled_search.hpp"

#include <atomic>
#include <mutex>
#include <stdexcept>
#include <string>
#include <tuple>
#include <vector>

namespace bp = boost::python;
using ik_service::compiled::Clock;
using ik_service::compiled::Index;
using ik_service::compiled::MatrixXd;
using ik_service::compiled::RowMatrixXd;
using ik_service::compiled::SearchOutcome;
using ik_service::compiled::SearchSpec;
using ik_service::compiled::VectorXd;

namespace
{

// How long a search keeps the GIL before it lets other Python threads run. Most solves end
// well within it, and giving the GIL away and taking it back costs a busy process (a node
// whose executor threads wait on it) more than such a solve; a long search (restarts, a
// timeout of seconds) releases it after this and runs beside the other threads.
constexpr auto kGilHold = std::chrono::milliseconds(1);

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

// Holds the GIL until `started` (or `release`), then lets it go for the rest of its
// lifetime (restored on any exit, exceptions included).
class GilRelease : public ik_service::compiled::LongSearch
{
public:
  GilRelease() = default;
  ~GilRelease() override
  {
    if (state_ != nullptr) {
      PyEval_RestoreThread(state_);
    }
  }
  GilRelease(const GilRelease &) = delete;
  GilRelease & operator=(const GilRelease &) = delete;
  void started() override {release();}
  void release()
  {
    if (state_ == nullptr) {
      state_ = PyEval_SaveThread();
    }
  }

private:
  PyThreadState * state_ = nullptr;
};

VectorXd to_vector(const bp::object & object, Py_ssize_t size, const char * name)
{
  Buffer buffer(object, size, false, name);
  return Eigen::Map<VectorXd>(buffer.data(), size);
}

std::vector<Index> to_indices(const bp::object & sequence)
{
  Py_ssize_t size = bp::len(sequence);
  std::vector<Index> indices(size);
  for (Py_ssize_t i = 0; i < size; ++i) {
    indices[i] = bp::extract<long>(sequence[i]);
  }
  return indices;
}

template<typename T>
T field(const bp::object & spec, const char * name)
{
  return bp::extract<T>(spec.attr(name));
}

// The SearchSpec of a CompiledSearchSpec (compiled.py), field by field.
SearchSpec spec_of(const bp::object & spec)
{
  SearchSpec s;
  s.m = field<Index>(spec, "m");
  s.k = field<Index>(spec, "k");
  s.n = field<Index>(spec, "n");
  for (Index id : to_indices(spec.attr("frame_ids"))) {
    if (id < 0) {
      throw std::invalid_argument("frame id out of range");
    }
    s.frame_ids.push_back(static_cast<pinocchio::FrameIndex>(id));
  }
  s.q_index = to_indices(spec.attr("q_index"));
  bp::object continuous = spec.attr("continuous");
  for (Py_ssize_t j = 0; j < bp::len(continuous); ++j) {
    s.continuous.push_back(bp::extract<bool>(continuous[j]));
  }
  s.lower = to_vector(spec.attr("lower"), s.m, "lower");
  s.upper = to_vector(spec.attr("upper"), s.m, "upper");
  bp::object world_in_base = spec.attr("world_in_base");
  s.has_world_in_base = !world_in_base.is_none();
  if (s.has_world_in_base) {
    VectorXd values = to_vector(world_in_base, 16, "world_in_base");
    s.world_in_base = Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(values.data());
  }
  VectorXd supports = to_vector(spec.attr("supports"), s.k * s.m, "supports");
  s.supports = Eigen::Map<RowMatrixXd>(supports.data(), s.k, s.m);
  VectorXd has_rotation = to_vector(spec.attr("has_rotation"), s.k, "has_rotation");
  s.has_rotation.assign(has_rotation.data(), has_rotation.data() + s.k);
  s.unit_weights = field<bool>(spec, "unit_weights");
  s.rows = to_indices(spec.attr("rows"));
  s.row_scale = to_vector(spec.attr("row_scale"), s.n, "row_scale");
  s.mask = to_vector(spec.attr("mask"), 6 * s.k, "mask");
  s.axis_tolerance = to_vector(spec.attr("axis_tolerance"), 6 * s.k, "axis_tolerance");
  s.norm_tolerance = to_vector(spec.attr("norm_tolerance"), 2 * s.k, "norm_tolerance");
  s.method = field<std::string>(spec, "method");
  s.damping = field<double>(spec, "damping");
  s.max_iterations = field<long>(spec, "max_iterations");
  s.stall_window = field<long>(spec, "stall_window");
  s.stall_ratio = field<double>(spec, "stall_ratio");
  s.closest = field<bool>(spec, "closest");
  s.rest_weight = field<double>(spec, "rest_weight");
  bp::object rest_posture = spec.attr("rest_posture");
  s.has_rest_posture = !rest_posture.is_none();
  if (s.has_rest_posture) {
    s.rest_posture = to_vector(rest_posture, s.m, "rest_posture");
  }
  if (s.stall_window < 1) {
    throw std::invalid_argument("stall_window must be at least 1");
  }
  bp::object constants = spec.attr("constants");
  ik_service::compiled::StepConstants & c = s.constants;
  c.hold_penalty = field<double>(constants, "hold_penalty");
  c.lambda_floor = field<double>(constants, "lambda_floor");
  c.lambda_ceiling = field<double>(constants, "lambda_ceiling");
  c.lambda_least_factor = field<double>(constants, "lambda_least_factor");
  c.lambda_failed_factor = field<double>(constants, "lambda_failed_factor");
  c.nu_initial = field<double>(constants, "nu_initial");
  c.nu_growth = field<double>(constants, "nu_growth");
  c.armijo_c = field<double>(constants, "armijo_c");
  c.smallest_step = field<double>(constants, "smallest_step");
  c.backtrack_factor = field<double>(constants, "backtrack_factor");
  c.gram_rcond = field<double>(constants, "gram_rcond");
  c.radius_initial = field<double>(constants, "radius_initial");
  c.radius_floor = field<double>(constants, "radius_floor");
  c.radius_shrink = field<double>(constants, "radius_shrink");
  c.radius_growth = field<double>(constants, "radius_growth");
  c.poor_ratio = field<double>(constants, "poor_ratio");
  c.good_ratio = field<double>(constants, "good_ratio");
  c.accept_ratio = field<double>(constants, "accept_ratio");
  c.largest_step = field<double>(constants, "largest_step");
  c.shift_floor = field<double>(constants, "shift_floor");
  c.shift_ceiling = field<double>(constants, "shift_ceiling");
  c.shift_up = field<double>(constants, "shift_up");
  c.shift_down = field<double>(constants, "shift_down");
  c.memory = field<long>(constants, "memory");
  c.bb_floor = field<double>(constants, "bb_floor");
  c.bb_ceiling = field<double>(constants, "bb_ceiling");
  c.tiny = field<double>(constants, "tiny");
  return s;
}

// The SearchOutcome fields in the order of a row of search_many's out_outcomes and of the
// tuple search and resume return (the module's OUTCOME_FIELDS, by which Python reads them).
constexpr const char * kOutcomeFields[] = {
  "attempts_started", "iterations", "timed_out", "complete", "found", "success",
  "position_error", "orientation_error"};
constexpr Py_ssize_t kOutcomeSize = sizeof(kOutcomeFields) / sizeof(kOutcomeFields[0]);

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

// The outcome as a Python tuple in kOutcomeFields' order: unpacked by position, it costs a
// solve a fifth of what reading eight attributes of a wrapped struct does.
bp::tuple outcome_tuple(const SearchOutcome & outcome)
{
  return bp::make_tuple(
    outcome.attempts_started, outcome.iterations, outcome.timed_out, outcome.complete,
    outcome.found, outcome.success, outcome.position_error, outcome.orientation_error);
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

// The compiled search of one problem, for Python: a `Search` behind a lock.
class BoundSearch
{
public:
  // model: pinocchio.Model (the reduced model, copied); spec: a CompiledSearchSpec.
  BoundSearch(const bp::object & model, const bp::object & spec)
  : search_(bp::extract<const pinocchio::Model &>(model)(), spec_of(spec))
  {
  }

  // Search.search for Python: poses (k, 4, 4), seed (m,), starts (a, m); out_theta (m,),
  // out_errors (k, 6) written once the outcome is complete. Returns the outcome's fields
  // (OUTCOME_FIELDS).
  bp::tuple search(
    const bp::object & poses, const bp::object & seed, const bp::object & starts,
    long attempts, double remaining, const bp::object & out_theta, const bp::object & out_errors)
  {
    const SearchSpec & spec = search_.spec();
    Buffer pose_buffer(poses, 16 * spec.k, false, "poses");
    Buffer seed_buffer(seed, spec.m, false, "seed");
    return outcome_tuple(
      run(&pose_buffer, &seed_buffer, attempts, starts, remaining, out_theta, out_errors));
  }

  // Search.resume for Python: more starts (a, m); the outcome's fields as `search`'s.
  bp::tuple resume(
    const bp::object & starts, double remaining, const bp::object & out_theta,
    const bp::object & out_errors)
  {
    return outcome_tuple(run(nullptr, nullptr, 0, starts, remaining, out_theta, out_errors));
  }

  // One worker of a batch of independent searches, with the GIL released throughout:
  // poses (count, k, 4, 4), seeds (count, m), the same starts (a, m) and attempts for each,
  // each search with `timeout` [s] from its own start. Takes the index of its next search
  // from queue (shared with the batch's other workers, each on a search of its own) until
  // none is left, and writes that search's rows of out_theta (count, m), out_errors
  // (count, k, 6) and out_outcomes (count, len(OUTCOME_FIELDS)). A search that is not
  // complete after the starts is left so (complete 0, its theta and errors unwritten).
  void search_many(
    TargetQueue & queue, const bp::object & poses, const bp::object & seeds,
    const bp::object & starts, long attempts, double timeout, const bp::object & out_theta,
    const bp::object & out_errors, const bp::object & out_outcomes)
  {
    const SearchSpec & spec = search_.spec();
    Py_ssize_t count = PyObject_Size(seeds.ptr());
    Py_ssize_t size = PyObject_Size(starts.ptr());
    if (count < 0 || size < 0) {
      bp::throw_error_already_set();
    }
    Buffer pose_buffer(poses, count * 16 * spec.k, false, "poses");
    Buffer seed_buffer(seeds, count * spec.m, false, "seeds");
    Buffer start_buffer(starts, size * spec.m, false, "starts");
    Buffer theta_buffer(out_theta, count * spec.m, true, "out_theta");
    Buffer errors_buffer(out_errors, count * 6 * spec.k, true, "out_errors");
    Buffer outcome_buffer(out_outcomes, count * kOutcomeSize, true, "out_outcomes");
    if (!Eigen::Map<const VectorXd>(seed_buffer.data(), count * spec.m).allFinite()) {
      throw std::invalid_argument("seeds must be finite");
    }
    GilRelease gil;
    gil.release();
    std::lock_guard<std::mutex> lock(mutex_);
    for (long i = queue.take(); i < count; i = queue.take()) {
      SearchOutcome outcome = search_.search(
        pose_buffer.data() + i * 16 * spec.k, seed_buffer.data() + i * spec.m,
        start_buffer.data(), size, attempts, timeout, theta_buffer.data() + i * spec.m,
        errors_buffer.data() + i * 6 * spec.k, nullptr, Clock::duration::zero());
      write_outcome(outcome, outcome_buffer.data() + i * kOutcomeSize);
    }
  }

  // `verify` of theta (m,) for the tests, with out_errors (6k,) the raw error twists.
  bp::tuple check(const bp::object & theta, const bp::object & out_errors)
  {
    std::lock_guard<std::mutex> lock(mutex_);
    const SearchSpec & spec = search_.spec();
    VectorXd values = to_vector(theta, spec.m, "theta");
    Buffer errors_buffer(out_errors, 6 * spec.k, true, "out_errors");
    VectorXd raw(6 * spec.k);
    std::tuple<bool, double, double> checked = search_.verify(values, raw);
    Eigen::Map<VectorXd>(errors_buffer.data(), 6 * spec.k) = raw;
    return bp::make_tuple(std::get<0>(checked), std::get<1>(checked), std::get<2>(checked));
  }

  // The kinematics of theta (m,) for the tests: raw (6k,) and the stacked Jacobian
  // (6k, m), written into out_raw and out_jacobian (row-major).
  void stacked_kinematics(
    const bp::object & theta, const bp::object & out_raw, const bp::object & out_jacobian)
  {
    std::lock_guard<std::mutex> lock(mutex_);
    const SearchSpec & spec = search_.spec();
    VectorXd values = to_vector(theta, spec.m, "theta");
    Buffer raw_buffer(out_raw, 6 * spec.k, true, "out_raw");
    Buffer jacobian_buffer(out_jacobian, 6 * spec.k * spec.m, true, "out_jacobian");
    VectorXd raw(6 * spec.k);
    MatrixXd stacked(6 * spec.k, spec.m);
    search_.kinematics(values, raw, stacked);
    Eigen::Map<VectorXd>(raw_buffer.data(), 6 * spec.k) = raw;
    Eigen::Map<RowMatrixXd>(jacobian_buffer.data(), 6 * spec.k, spec.m) = stacked;
  }

  // The placement (4, 4) and LOCAL_WORLD_ALIGNED Jacobian (6, m) of any frame of the
  // copied model at Pinocchio's q (nq,), for the tests (no base transform).
  void frame_kinematics(
    const bp::object & q, long frame_id, const bp::object & out_placement,
    const bp::object & out_jacobian)
  {
    std::lock_guard<std::mutex> lock(mutex_);
    const SearchSpec & spec = search_.spec();
    if (frame_id < 0) {
      throw std::invalid_argument("frame id out of range");
    }
    Py_ssize_t nq = PyObject_Size(q.ptr());
    if (nq < 0) {
      bp::throw_error_already_set();
    }
    VectorXd values = to_vector(q, nq, "q");
    Buffer placement_buffer(out_placement, 16, true, "out_placement");
    Buffer jacobian_buffer(out_jacobian, 6 * spec.m, true, "out_jacobian");
    Eigen::Matrix4d placement;
    MatrixXd jacobian;
    search_.frame_kinematics(
      values, static_cast<pinocchio::FrameIndex>(frame_id), placement, jacobian);
    Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(placement_buffer.data()) =
      placement;
    Eigen::Map<RowMatrixXd>(jacobian_buffer.data(), 6, spec.m) = jacobian;
  }

private:
  // The body of `search` (poses and seed given) and of `resume` (null).
  SearchOutcome run(
    Buffer * poses, Buffer * seed, long attempts, const bp::object & starts, double remaining,
    const bp::object & out_theta, const bp::object & out_errors)
  {
    const SearchSpec & spec = search_.spec();
    Py_ssize_t size = PyObject_Size(starts.ptr());
    if (size < 0) {
      bp::throw_error_already_set();
    }
    Buffer start_buffer(starts, size * spec.m, false, "starts");
    Buffer theta_buffer(out_theta, spec.m, true, "out_theta");
    Buffer errors_buffer(out_errors, 6 * spec.k, true, "out_errors");
    if (seed != nullptr && !Eigen::Map<const VectorXd>(seed->data(), spec.m).allFinite()) {
      throw std::invalid_argument("seed must be finite");
    }
    GilRelease gil;  // declared first: the lock is released before the GIL returns
    if (!mutex_.try_lock()) {  // never wait on the lock while holding the GIL
      gil.release();
      mutex_.lock();
    }
    std::lock_guard<std::mutex> lock(mutex_, std::adopt_lock);
    if (poses != nullptr) {
      return search_.search(
        poses->data(), seed->data(), start_buffer.data(), size, attempts, remaining,
        theta_buffer.data(), errors_buffer.data(), &gil, kGilHold);
    }
    return search_.resume(
      start_buffer.data(), size, remaining, theta_buffer.data(), errors_buffer.data(), &gil);
  }

  ik_service::compiled::Search search_;
  std::mutex mutex_;
};

void translate_invalid_argument(const std::invalid_argument & error)
{
  PyErr_SetString(PyExc_ValueError, error.what());
}

}  // namespace

BOOST_PYTHON_MODULE(_compiled)
{
  bp::register_exception_translator<std::invalid_argument>(&translate_invalid_argument);
  bp::list fields;
  for (const char * name : kOutcomeFields) {
    fields.append(name);
  }
  bp::scope().attr("OUTCOME_FIELDS") = bp::tuple(fields);
  bp::list methods;
  for (const char * name : ik_service::compiled::kMethods) {
    methods.append(name);
  }
  bp::scope().attr("METHODS") = bp::tuple(methods);
  bp::class_<TargetQueue, boost::noncopyable>(
    "TargetQueue", "The targets of one batch, taken in turn by the search of each worker.",
    bp::init<>(bp::args("self")));
  bp::class_<BoundSearch, boost::noncopyable>(
    "Search", "The compiled search of one problem, with the step of its spec's method.",
    bp::init<bp::object, bp::object>(bp::args("self", "model", "spec")))
  .def(
    "search", &BoundSearch::search,
    bp::args("self", "poses", "seed", "starts", "attempts", "remaining", "out_theta",
    "out_errors"))
  .def(
    "resume", &BoundSearch::resume,
    bp::args("self", "starts", "remaining", "out_theta", "out_errors"))
  .def(
    "search_many", &BoundSearch::search_many,
    bp::args("self", "queue", "poses", "seeds", "starts", "attempts", "timeout", "out_theta",
    "out_errors", "out_outcomes"))
  .def("check", &BoundSearch::check, bp::args("self", "theta", "out_errors"))
  .def(
    "stacked_kinematics", &BoundSearch::stacked_kinematics,
    bp::args("self", "theta", "out_raw", "out_jacobian"))
  .def(
    "frame_kinematics", &BoundSearch::frame_kinematics,
    bp::args("self", "q", "frame_id", "out_placement", "out_jacobian"));
}

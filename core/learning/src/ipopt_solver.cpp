#include "ipopt_solver.hpp"

#include <spdlog/spdlog.h>

#include <IpIpoptApplication.hpp>
#include <IpJournalist.hpp>
#include <IpTNLP.hpp>
#include <chrono>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <exception>
#include <mutex>
#include <string>

#include "stop_internal.hpp"

namespace attractor::core::internal {
namespace {

using Ipopt::Index;
using Ipopt::Number;

// Ipopt's default "infinite" bound (nlp_lower_bound_inf / nlp_upper_bound_inf).
constexpr Number kInfinity = 1e19;
// Constraint violation below which an iterate counts as feasible for the stall test.
constexpr Number kFeasibilityTolerance = 1e-8;

// Forwards Ipopt's output, line by line, to spdlog at debug level.
class SpdlogJournal : public Ipopt::Journal {
 public:
  explicit SpdlogJournal(Ipopt::EJournalLevel level) : Ipopt::Journal("attractor_spdlog", level) {}
  ~SpdlogJournal() override { Emit(/*all=*/true); }

 protected:
  void PrintImpl(Ipopt::EJournalCategory, Ipopt::EJournalLevel, const char* str) override {
    buffer_ += str;
    Emit(/*all=*/false);
  }
  void PrintfImpl(Ipopt::EJournalCategory, Ipopt::EJournalLevel, const char* format,
                  va_list ap) override {
    va_list copy;
    va_copy(copy, ap);
    const int size = std::vsnprintf(nullptr, 0, format, copy);
    va_end(copy);
    if (size > 0) {
      std::string text(static_cast<size_t>(size) + 1, '\0');
      std::vsnprintf(text.data(), text.size(), format, ap);
      text.resize(static_cast<size_t>(size));
      buffer_ += text;
    }
    Emit(/*all=*/false);
  }
  void FlushBufferImpl() override {}

 private:
  void Emit(bool all) {
    size_t start = 0;
    for (size_t nl = buffer_.find('\n'); nl != std::string::npos; nl = buffer_.find('\n', start)) {
      spdlog::debug("ipopt: {}", buffer_.substr(start, nl - start));
      start = nl + 1;
    }
    buffer_.erase(0, start);
    if (all && !buffer_.empty()) {
      spdlog::debug("ipopt: {}", buffer_);
      buffer_.clear();
    }
  }
  std::string buffer_;
};

// Ipopt's view of a DenseNlp: dense Jacobian (row-major) and dense lower-triangular Hessian.
class DenseTnlp : public Ipopt::TNLP {
 public:
  DenseTnlp(const DenseNlp& nlp, const NlpSolverOptions& options)
      : nlp_(nlp),
        n_(nlp.num_variables()),
        m_(nlp.num_constraints()),
        max_seconds_(options.max_seconds),
        objective_tolerance_(options.objective_tolerance),
        stall_iterations_(options.stall_iterations),
        start_time_(std::chrono::steady_clock::now()),
        z_(nlp.StartingPoint()),
        jac_(m_, n_),
        hess_(n_, n_) {}

  bool get_nlp_info(Index& n, Index& m, Index& nnz_jac_g, Index& nnz_h_lag,
                    IndexStyleEnum& index_style) override {
    n = n_;
    m = m_;
    nnz_jac_g = n_ * m_;
    nnz_h_lag = n_ * (n_ + 1) / 2;
    index_style = C_STYLE;
    return true;
  }

  bool get_bounds_info(Index n, Number* x_l, Number* x_u, Index m, Number* g_l,
                       Number* g_u) override {
    for (Index i = 0; i < n; ++i) {
      x_l[i] = -kInfinity;
      x_u[i] = kInfinity;
    }
    if (m > 0) {
      const Eigen::VectorXd lower = nlp_.ConstraintLower();
      const Eigen::VectorXd upper = nlp_.ConstraintUpper();
      if (lower.size() != m || upper.size() != m) return false;
      for (Index i = 0; i < m; ++i) {
        g_l[i] = lower(i);
        g_u[i] = upper(i);
      }
    }
    return true;
  }

  bool get_starting_point(Index n, bool init_x, Number* x, bool init_z, Number* z_l, Number* z_u,
                          Index m, bool init_lambda, Number* lambda) override {
    if (init_x) {
      const Eigen::VectorXd start = nlp_.StartingPoint();
      if (start.size() != n) return false;
      Eigen::Map<Eigen::VectorXd>(x, n) = start;
    }
    if (init_z) {
      Eigen::Map<Eigen::VectorXd>(z_l, n).setZero();
      Eigen::Map<Eigen::VectorXd>(z_u, n).setZero();
    }
    if (init_lambda) Eigen::Map<Eigen::VectorXd>(lambda, m).setZero();
    return true;
  }

  bool eval_f(Index n, const Number* x, bool, Number& obj_value) override {
    return Guard([&] {
      obj_value = nlp_.Objective(Eigen::Map<const Eigen::VectorXd>(x, n));
      return std::isfinite(obj_value);
    });
  }

  bool eval_grad_f(Index n, const Number* x, bool, Number* grad_f) override {
    return Guard([&] {
      Eigen::Map<Eigen::VectorXd> grad(grad_f, n);
      nlp_.Gradient(Eigen::Map<const Eigen::VectorXd>(x, n), grad);
      return grad.allFinite();
    });
  }

  bool eval_g(Index n, const Number* x, bool, Index m, Number* g) override {
    if (m == 0) return true;
    return Guard([&] {
      Eigen::Map<Eigen::VectorXd> values(g, m);
      nlp_.Constraints(Eigen::Map<const Eigen::VectorXd>(x, n), values);
      return values.allFinite();
    });
  }

  bool eval_jac_g(Index n, const Number* x, bool, Index m, Index nele_jac, Index* i_row,
                  Index* j_col, Number* values) override {
    if (nele_jac != n * m) return false;
    if (values == nullptr) {
      Index e = 0;
      for (Index i = 0; i < m; ++i) {
        for (Index j = 0; j < n; ++j, ++e) {
          i_row[e] = i;
          j_col[e] = j;
        }
      }
      return true;
    }
    return Guard([&] {
      nlp_.Jacobian(Eigen::Map<const Eigen::VectorXd>(x, n), jac_);
      Index e = 0;
      for (Index i = 0; i < m; ++i) {
        for (Index j = 0; j < n; ++j, ++e) values[e] = jac_(i, j);
      }
      return jac_.allFinite();
    });
  }

  bool eval_h(Index n, const Number* x, bool, Number obj_factor, Index m, const Number* lambda,
              bool, Index nele_hess, Index* i_row, Index* j_col, Number* values) override {
    if (nele_hess != n * (n + 1) / 2) return false;
    if (values == nullptr) {
      Index e = 0;
      for (Index i = 0; i < n; ++i) {
        for (Index j = 0; j <= i; ++j, ++e) {
          i_row[e] = i;
          j_col[e] = j;
        }
      }
      return true;
    }
    return Guard([&] {
      const Eigen::VectorXd multipliers =
          m > 0 ? Eigen::VectorXd(Eigen::Map<const Eigen::VectorXd>(lambda, m)) : Eigen::VectorXd();
      nlp_.LagrangianHessian(Eigen::Map<const Eigen::VectorXd>(x, n), obj_factor, multipliers,
                             hess_);
      Index e = 0;
      for (Index i = 0; i < n; ++i) {
        for (Index j = 0; j <= i; ++j, ++e) values[e] = hess_(i, j);
      }
      return hess_.allFinite();
    });
  }

  void finalize_solution(Ipopt::SolverReturn, Index n, const Number* x, const Number*,
                         const Number*, Index, const Number*, const Number*, Number obj_value,
                         const Ipopt::IpoptData*, Ipopt::IpoptCalculatedQuantities*) override {
    if (x == nullptr) return;
    const Eigen::Map<const Eigen::VectorXd> final_x(x, n);
    if (final_x.allFinite()) {
      z_ = final_x;
      objective_ = obj_value;
      finalized_ = true;
    }
  }

  bool intermediate_callback(Ipopt::AlgorithmMode mode, Index iter, Number obj_value, Number inf_pr,
                             Number, Number, Number, Number, Number, Number, Index,
                             const Ipopt::IpoptData*, Ipopt::IpoptCalculatedQuantities*) override {
    iterations_ = iter;
    if (internal::StopPending()) return false;  // FitModel / Update report the stop
    internal::ReportProgress("optimization", iter, 0);
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start_time_).count();
    if (elapsed > max_seconds_) {
      timed_out_ = true;
      return false;
    }
    if (objective_tolerance_ > 0.0 && mode == Ipopt::RegularMode && std::isfinite(obj_value)) {
      const bool feasible = m_ == 0 || inf_pr <= kFeasibilityTolerance;
      if (feasible) {
        if (!has_best_ || obj_value < best_ - objective_tolerance_) {
          last_improvement_ = iter;
        }
        if (!has_best_ || obj_value < best_) best_ = obj_value;
        has_best_ = true;
        if (iter - last_improvement_ >= stall_iterations_ &&
            obj_value <= best_ + objective_tolerance_) {
          stalled_ = true;
          return false;
        }
      }
    }
    return true;
  }

  const Eigen::VectorXd& z() const { return z_; }
  int iterations() const { return iterations_; }
  bool timed_out() const { return timed_out_; }
  bool stalled() const { return stalled_; }
  bool finalized() const { return finalized_; }
  double objective() const { return objective_; }

 private:
  // Ipopt's callbacks must not throw: any exception becomes an evaluation error.
  template <typename F>
  static bool Guard(F&& f) {
    try {
      return f();
    } catch (const std::exception& e) {
      spdlog::warn("ipopt callback failed: {}", e.what());
      return false;
    } catch (...) {
      return false;
    }
  }

  const DenseNlp& nlp_;
  Index n_;
  Index m_;
  double max_seconds_;
  double objective_tolerance_;
  int stall_iterations_;
  std::chrono::steady_clock::time_point start_time_;
  Eigen::VectorXd z_;
  Eigen::MatrixXd jac_;
  Eigen::MatrixXd hess_;
  int iterations_ = 0;
  bool timed_out_ = false;
  bool stalled_ = false;
  bool has_best_ = false;
  double best_ = 0.0;
  int last_improvement_ = 0;
  bool finalized_ = false;
  double objective_ = 0.0;
};

const char* StatusName(Ipopt::ApplicationReturnStatus status) {
  switch (status) {
    case Ipopt::Solve_Succeeded:
      return "Solve_Succeeded";
    case Ipopt::Solved_To_Acceptable_Level:
      return "Solved_To_Acceptable_Level";
    case Ipopt::Infeasible_Problem_Detected:
      return "Infeasible_Problem_Detected";
    case Ipopt::Search_Direction_Becomes_Too_Small:
      return "Search_Direction_Becomes_Too_Small";
    case Ipopt::Diverging_Iterates:
      return "Diverging_Iterates";
    case Ipopt::User_Requested_Stop:
      return "User_Requested_Stop";
    case Ipopt::Feasible_Point_Found:
      return "Feasible_Point_Found";
    case Ipopt::Maximum_Iterations_Exceeded:
      return "Maximum_Iterations_Exceeded";
    case Ipopt::Restoration_Failed:
      return "Restoration_Failed";
    case Ipopt::Error_In_Step_Computation:
      return "Error_In_Step_Computation";
    case Ipopt::Maximum_CpuTime_Exceeded:
      return "Maximum_CpuTime_Exceeded";
    case Ipopt::Not_Enough_Degrees_Of_Freedom:
      return "Not_Enough_Degrees_Of_Freedom";
    case Ipopt::Invalid_Problem_Definition:
      return "Invalid_Problem_Definition";
    case Ipopt::Invalid_Option:
      return "Invalid_Option";
    case Ipopt::Invalid_Number_Detected:
      return "Invalid_Number_Detected";
    case Ipopt::Unrecoverable_Exception:
      return "Unrecoverable_Exception";
    case Ipopt::NonIpopt_Exception_Thrown:
      return "NonIpopt_Exception_Thrown";
    case Ipopt::Insufficient_Memory:
      return "Insufficient_Memory";
    case Ipopt::Internal_Error:
      return "Internal_Error";
  }
  return "Unknown_Status";
}

std::mutex& IpoptMutex() {
  static std::mutex mutex;
  return mutex;
}

}  // namespace

NlpOutcome SolveWithIpopt(const DenseNlp& nlp, const NlpSolverOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  NlpOutcome outcome;
  outcome.z = nlp.StartingPoint();
  const std::lock_guard<std::mutex> lock(IpoptMutex());

  // No console journal at all: nothing can reach stdout. Output, when asked for, goes to spdlog.
  Ipopt::SmartPtr<Ipopt::IpoptApplication> app =
      new Ipopt::IpoptApplication(/*create_console_out=*/false);
  if (options.log_level > 0) {
    Ipopt::SmartPtr<Ipopt::Journal> journal =
        new SpdlogJournal(static_cast<Ipopt::EJournalLevel>(options.log_level));
    app->Jnlst()->AddJournal(journal);
  }
  Ipopt::SmartPtr<Ipopt::OptionsList> ipopt_options = app->Options();
  ipopt_options->SetStringValue("sb", "yes");
  ipopt_options->SetIntegerValue("print_level", options.log_level);
  ipopt_options->SetNumericValue("tol", options.tolerance);
  ipopt_options->SetIntegerValue("max_iter", options.max_iterations);
  ipopt_options->SetIntegerValue("mumps_mem_percent", options.mumps_mem_percent);
  ipopt_options->SetStringValue("hessian_approximation", "exact");
  ipopt_options->SetStringValue("check_derivatives_for_naninf", "yes");

  // "" skips the ipopt.opt file Ipopt would otherwise read from the working directory.
  Ipopt::ApplicationReturnStatus status = app->Initialize("");
  if (status != Ipopt::Solve_Succeeded) {
    outcome.status_name = StatusName(status);
    outcome.objective = nlp.Objective(outcome.z);
    outcome.seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return outcome;
  }
  // `tnlp` owns the adapter; `adapter` is a view for reading the results back.
  auto* adapter = new DenseTnlp(nlp, options);
  const Ipopt::SmartPtr<Ipopt::TNLP> tnlp = adapter;
  try {
    status = app->OptimizeTNLP(tnlp);
  } catch (...) {
    status = Ipopt::NonIpopt_Exception_Thrown;
  }
  outcome.iterations = adapter->iterations();
  if (adapter->finalized()) outcome.z = adapter->z();
  outcome.objective = nlp.Objective(outcome.z);
  if (adapter->timed_out()) {
    outcome.status_name = "Time_Limit_Exceeded";
    outcome.status = NlpStatus::kAcceptable;
  } else if (adapter->stalled()) {
    outcome.status_name = "Objective_Stalled";
    outcome.status = NlpStatus::kSolved;
  } else {
    outcome.status_name = StatusName(status);
    switch (status) {
      case Ipopt::Solve_Succeeded:
        outcome.status = NlpStatus::kSolved;
        break;
      case Ipopt::Solved_To_Acceptable_Level:
      case Ipopt::Maximum_Iterations_Exceeded:
      case Ipopt::Maximum_CpuTime_Exceeded:
        outcome.status = NlpStatus::kAcceptable;
        break;
      default:
        outcome.status = NlpStatus::kFailed;
        break;
    }
  }
  outcome.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return outcome;
}

}  // namespace attractor::core::internal

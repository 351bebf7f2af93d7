// The entry points of the compiled period (loop.hpp): many runs on threads, the continuous
// right-hand side and the online step, each a Period (period.hpp) over the parts' forms.
#include "loop.hpp"

#include <algorithm>
#include <atomic>
#include <stdexcept>
#include <string>
#include <thread>
#include <type_traits>
#include <vector>

#include "period.hpp"

namespace armtrack {

namespace {

// "what: expected n numbers, got m" unless x has n entries (or none, where allowed).
void sized(const char* what, Eigen::Index size, Eigen::Index n, bool optional = false) {
  if ((optional && size == 0) || size == n) return;
  throw std::invalid_argument(std::string(what) + ": expected " + std::to_string(n) + " numbers, got " +
                              std::to_string(size));
}

void square(const char* what, const Mat& m, Eigen::Index nv, bool optional = false) {
  if (optional && m.size() == 0) return;
  if (m.rows() != nv || m.cols() != nv)
    throw std::invalid_argument(std::string(what) + ": expected a (" + std::to_string(nv) + ", " +
                                std::to_string(nv) + ") matrix, got (" + std::to_string(m.rows()) + ", " +
                                std::to_string(m.cols()) + ")");
}

// The adaptive form's sizes: p = 10 per body (+ 2 nv with friction) parameters, one floor per body.
void check_adaptive(const AdaptiveBacksteppingForm& f, Eigen::Index nv) {
  square("AdaptiveBacksteppingForm.Lambda1", f.Lambda1, nv);
  square("AdaptiveBacksteppingForm.K1", f.K1, nv);
  const Eigen::Index bodies = f.model.model->njoints - 1, p = 10 * bodies + (f.friction ? 2 * nv : 0);
  sized("AdaptiveBacksteppingForm.nominal", f.nominal.size(), p);
  sized("AdaptiveBacksteppingForm.rates", f.rates.size(), p);
  sized("AdaptiveBacksteppingForm.floor", f.floor.size(), bodies);
  if (!(f.friction_velocity > 0)) throw std::invalid_argument("AdaptiveBacksteppingForm: friction_velocity > 0");
}

void check_law(const ControlLaw& law, Eigen::Index nv) {
  std::visit(
      [nv](const auto& f) {
        using T = std::decay_t<decltype(f)>;
        if constexpr (std::is_same_v<T, BacksteppingForm>) {
          square("BacksteppingForm.Lambda1", f.Lambda1, nv);
          square("BacksteppingForm.K1", f.K1, nv);
        } else if constexpr (std::is_same_v<T, SlotineLiForm>) {
          square("SlotineLiForm.Lambda", f.Lambda, nv);
          square("SlotineLiForm.K_D", f.K_D, nv);
        } else if constexpr (std::is_same_v<T, DisturbanceObserverForm>) {
          square("DisturbanceObserverForm.Lambda1", f.Lambda1, nv);
          square("DisturbanceObserverForm.K1", f.K1, nv);
          sized("DisturbanceObserverForm.bandwidth", f.bandwidth.size(), nv);
          sized("DisturbanceObserverForm.deadband", f.deadband.size(), nv);
        } else if constexpr (std::is_same_v<T, IntegralBacksteppingForm>) {
          square("IntegralBacksteppingForm.Lambda1", f.Lambda1, nv);
          square("IntegralBacksteppingForm.K1", f.K1, nv);
          square("IntegralBacksteppingForm.Lambda_I", f.Lambda_I, nv);
          if (f.limits) sized("IntegralBacksteppingForm.limits", f.limits->size(), nv);
        } else if constexpr (std::is_same_v<T, AdaptiveBacksteppingForm>) {
          check_adaptive(f, nv);
        } else {
          square("K_p", f.K_p, nv);
          square("K_d", f.K_d, nv);
        }
      },
      law);
}

bool has_own_state(const ControlLaw& law) {
  return std::holds_alternative<DisturbanceObserverForm>(law) || std::holds_alternative<IntegralBacksteppingForm>(law) ||
         std::holds_alternative<AdaptiveBacksteppingForm>(law);
}

void check_observer(const ObserverForm& obs, Eigen::Index nv, bool sampled) {
  std::visit(
      [nv, sampled](const auto& f) {
        using T = std::decay_t<decltype(f)>;
        if constexpr (std::is_same_v<T, LinearObserverForm>) {
          square("LinearObserverForm.L_d", f.L_d, nv);
          if (sampled && f.discretization == Discretization::exact) {
            if (!f.exact_gain) throw std::invalid_argument("LinearObserverForm: the exact rule needs exact_gain");
            square("LinearObserverForm.exact_gain", *f.exact_gain, nv);
          }
        } else if constexpr (std::is_same_v<T, DirtyDerivativeForm>) {
          square("DirtyDerivativeForm.bandwidth", f.bandwidth, nv);
        } else if constexpr (std::is_same_v<T, KalmanForm>) {
          sized("KalmanForm.K_q", f.K_q.size(), nv);
          sized("KalmanForm.K_v", f.K_v.size(), nv);
        } else if constexpr (std::is_same_v<T, HighGainForm>) {
          if (sampled && !f.transition) throw std::invalid_argument("HighGainForm: a sampled loop needs transition");
        } else if constexpr (std::is_same_v<T, ModelBasedForm>) {
          square("ModelBasedForm.L_p", f.L_p, nv);
          square("ModelBasedForm.L_v", f.L_v, nv);
        }
      },
      obs);
}

}  // namespace

const Model& model_of(const ControllerForm& form) {
  const auto inner = [](const ControlLaw& law) -> const Model& {
    return std::visit([](const auto& f) -> const Model& { return f.model; }, law);
  };
  if (const auto* lim = std::get_if<TorqueLimitedForm>(&form)) return inner(lim->controller);
  if (const auto* ff = std::get_if<FrictionFeedforwardForm>(&form)) return inner(ff->controller);
  return std::visit(
      [](const auto& f) -> const Model& {
        using T = std::decay_t<decltype(f)>;
        if constexpr (std::is_same_v<T, TorqueLimitedForm> || std::is_same_v<T, FrictionFeedforwardForm>) {
          throw std::logic_error("unreachable");
        } else {
          return f.model;
        }
      },
      form);
}

Eigen::Index controller_state_size(const ControllerForm& form) {
  if (const auto* f = std::get_if<IntegralBacksteppingForm>(&form)) return f->Lambda1.rows();
  if (const auto* f = std::get_if<AdaptiveBacksteppingForm>(&form)) return f->nominal.size();
  return 0;
}

const Model& model_of(const ObserverForm& form) {
  return std::visit([](const auto& f) -> const Model& { return f.model; }, form);
}

void check_forms(const Setup& setup, const ControllerForm& ctrl, const ObserverForm& obs, bool sampled) {
  const Eigen::Index nv = setup.plant_model->nv;
  if (model_of(ctrl).model.get() != setup.ctrl_model.get() || model_of(obs).model.get() != setup.obs_model.get())
    throw std::invalid_argument("the runs' controllers (or observers) run on different models; one model each");
  const ControlLaw law = law_of(ctrl);
  check_law(law, nv);
  if (const auto* lim = std::get_if<TorqueLimitedForm>(&ctrl)) sized("TorqueLimitedForm.limits", lim->limits.size(), nv);
  if (const auto* ff = std::get_if<FrictionFeedforwardForm>(&ctrl)) {
    sized("FrictionFeedforwardForm.damping", ff->damping.size(), nv);
    sized("FrictionFeedforwardForm.friction", ff->friction.size(), nv);
    sized("FrictionFeedforwardForm.friction_velocity", ff->friction_velocity.size(), nv);
    if (!(ff->friction_velocity.array() > 0).all())
      throw std::invalid_argument("FrictionFeedforwardForm: friction_velocity > 0 in every joint");
    if (has_own_state(law)) throw std::invalid_argument("FrictionFeedforwardForm: wraps a law without a state");
  }
  check_observer(obs, nv, sampled);
  if (!sampled && has_own_state(law))
    throw std::invalid_argument("a controller with a state of its own: a sampled-loop form (continuous mode "
                                "integrates its state in Python)");
}

void run_batch(const Setup& setup, const RunIn* in, RunOut* out, long n_runs, int threads) {
  std::atomic<long> next{0};
  auto work = [&]() {
    detail::Period period(setup);
    for (long i = next++; i < n_runs; i = next++) {
      period.configure(*in[i].controller, *in[i].observer);
      period.run(in[i], out[i]);
    }
  };
  const int n = std::max(1, static_cast<int>(std::min<long>(threads, n_runs)));
  std::vector<std::thread> pool;
  for (int i = 1; i < n; ++i) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
}

struct ContinuousRhs::Impl {
  Impl(const Setup& s, const Vec& q0_, const Vec& qh0) : setup(s), period(setup), q0(q0_), q_hat0(qh0) {}
  Setup setup;
  detail::Period period;
  Vec q0, q_hat0;
};

ContinuousRhs::ContinuousRhs(const Setup& setup, const ControllerForm& ctrl, const ObserverForm& obs, const Vec& q0,
                             const Vec& q_hat0)
    : impl_(std::make_unique<Impl>(setup, q0, q_hat0)) {
  impl_->period.configure(ctrl, obs);
  if (!impl_->period.has_continuous_form())
    throw std::invalid_argument("ContinuousRhs: this observer is a sampled-data filter (no continuous form)");
}

ContinuousRhs::~ContinuousRhs() = default;

Eigen::Index ContinuousRhs::tangent_size() const { return impl_->period.tangent_size(); }

void ContinuousRhs::eval(const double* y, const double* th_d, const double* v_d, const double* a_d, double* ydot) {
  impl_->period.continuous_rhs(impl_->q0, impl_->q_hat0, y, th_d, v_d, a_d, ydot);
}

void ContinuousRhs::record(const double* y, const double* th_d, const double* v_d, const double* a_d,
                           const Vec& theta0, double* v_hat, double* tau, double* q_hat) {
  impl_->period.continuous_record(impl_->q0, impl_->q_hat0, theta0, y, th_d, v_d, a_d, v_hat, tau, q_hat);
}

struct OnlineStep::Impl {
  Impl(const Setup& s, long n_, const double* q, const double* v, const double* a)
      : setup(s), period(setup), q_ref(q, n_, s.ctrl_model->nq), v_ref(v, n_, s.ctrl_model->nv),
        a_ref(a, n_, s.ctrl_model->nv), n(n_) {}
  Setup setup;
  detail::Period period;
  ConstRowMap q_ref, v_ref, a_ref;
  long n;
};

OnlineStep::OnlineStep(const Setup& setup, const ControllerForm& ctrl, const ObserverForm& obs, long n,
                       const double* q_ref, const double* v_ref, const double* a_ref)
    : impl_(std::make_unique<Impl>(setup, n, q_ref, v_ref, a_ref)), nq_(setup.ctrl_model->nq) {
  if (std::holds_alternative<TrueVelocityForm>(obs))
    throw std::invalid_argument("OnlineStep: a true-velocity observer needs the plant's q̇, which an online loop lacks");
  if (has_own_state(law_of(ctrl)))
    throw std::invalid_argument("OnlineStep: a controller with a state of its own runs online in Python");
  impl_->period.configure(ctrl, obs);
}

OnlineStep::~OnlineStep() = default;

void OnlineStep::start(const double* q_hat0) { impl_->period.online_start(Eigen::Map<const Vec>(q_hat0, nq_)); }

void OnlineStep::step(long k, const double* q, double* tau, double* v_hat, double* q_hat) {
  if (k < 0 || k >= impl_->n) throw std::out_of_range("OnlineStep: sample index outside the reference grid");
  impl_->period.online_step(k, Eigen::Map<const Vec>(q, nq_), impl_->q_ref, impl_->v_ref, impl_->a_ref, tau, v_hat,
                            q_hat);
}

}  // namespace armtrack

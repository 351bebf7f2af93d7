// The sample period of armtrack's sampled loop; equations in loop.hpp. The arithmetic follows
// the Python parts term by term (same operations in the same order), so both paths agree to
// round-off.
#include "loop.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <thread>
#include <vector>

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/rnea.hpp>

namespace armtrack {

namespace {

// A ring of the last d + 1 vectors: push x_k, read x_{max(k−d, 0)} (a delay line of d samples).
struct Delay {
  Mat buf;  // (nv, d + 1), column k mod (d + 1)
  int d = 0;
  void reset(Eigen::Index nv, int delay) {
    d = delay;
    buf.setZero(nv, d + 1);
  }
  // Stores x as sample k and returns sample max(k − d, 0).
  auto push(long k, const Vec& x) {
    buf.col(k % (d + 1)) = x;
    return buf.col(std::max(k - d, 0L) % (d + 1));
  }
};

// A gain matrix (nv, nv) and, when it is diagonal, its diagonal: G x is then the elementwise
// product, the same numbers as the dense product (the zero terms are exact).
struct Gain {
  Mat m;
  Vec d;
  bool diag = false;
  void set(const double* p, Eigen::Index n) {
    m = ConstRowMap(p, n, n);
    d = m.diagonal();
    Mat off = m;
    off.diagonal().setZero();
    diag = off.cwiseAbs().maxCoeff() == 0.0;
  }
  template <class X>
  void apply(const X& x, Vec& out) const {
    if (diag) {
      out = d.cwiseProduct(x);
    } else {
      out.noalias() = m * x;
    }
  }
};

// Pinocchio's algorithms are called with the argument types its library instantiates
// (Eigen::Ref<const VectorXd> for the dynamics, VectorXd for the configuration operations), so
// this unit links to them instead of instantiating them again (build time and memory).
using CRef = Eigen::Ref<const Vec>;

// q1 ⊖ q0 and q ⊕ v on `m`, as plain sums where the model is a vector space (`flat`).
inline void diff(const pinocchio::Model& m, bool flat, const Vec& q0, const Vec& q1, Vec& out) {
  if (flat) {
    out = q1 - q0;
  } else {
    pinocchio::difference(m, q0, q1, out);
  }
}
inline void integ(const pinocchio::Model& m, bool flat, const Vec& q, const Vec& v, Vec& out) {
  if (flat) {
    out = q + v;
  } else {
    pinocchio::integrate(m, q, v, out);
  }
}

class Period {
 public:
  Period(const Models& m, const LoopSpec& s)
      : models_(m), spec_(s), pdata_(m.plant), cdata_(m.ctrl), nv_(m.plant.nv), nq_(m.plant.nq),
        neutral_(pinocchio::neutral(m.plant)), flat_p_(is_vector_space(m.plant)),
        flat_c_(is_vector_space(m.ctrl)), flat_o_(is_vector_space(m.obs)) {
    for (Vec* x : {&theta_, &meas_, &e_, &v_hat_, &z1_, &v_r_, &s_, &u_, &w_, &tau_, &last_, &arg1_, &arg2_, &dx_,
                   &step_, &total_, &a1_, &a2_, &a3_, &a4_, &v2_, &v3_, &v4_, &tau_net_, &zero_, &tmp_, &x_, &v_,
                   &delta_, &theta_rec_})
      x->setZero(nv_);
    for (Vec* x : {&q_meas_, &q_stage_, &q_, &state_, &next_, &q_d_, &q_next_, &y_prev_}) x->setZero(nq_);
    for (Vec* x : {&th_, &s_tan_, &delayed_}) x->setZero(nv_);
    c_u_ = 0.5 / std::sqrt(2.0);
  }

  // Λ1, K1, L (and the exact rule's G, or nullptr): row-major (nv, nv).
  void set_gains(const double* Lambda1, const double* K1, const double* L, const double* G) {
    L1_.set(Lambda1, nv_);
    K1_.set(K1, nv_);
    L_.set(L, nv_);
    if (G != nullptr) G_.set(G, nv_);
  }

  void run(const RunIn& in, RunOut& out);

  // The measurement half of one period for an outside clock (OnlineStep): the observer
  // advances from the last sample k_prev to k (the last measurement and torque held), then
  // q̂̇_k and u_k from q_k. Writes u_k, q̂̇_k and the observer's q̂ after the advance.
  void online_start(const Vec& q_hat0) {
    state_ = q_hat0;
    k_prev_ = -1;
  }
  void online_step(long k, const Eigen::Map<const Vec>& q, const ConstRowMap& q_ref, const ConstRowMap& v_ref,
                   const ConstRowMap& a_ref, double* tau, double* v_hat, double* q_hat);

  // ẏ of the continuous loop (ContinuousRhs) at y = (x, q̇, s), from q0 and q̂0.
  void continuous_rhs(const Vec& q0, const Vec& q_hat0, const double* y, const double* th_d, const double* v_d,
                      const double* a_d, double* ydot);

 private:
  const Vec& measure(const Vec& q, const double* noise, long k, RunOut& out);
  const Vec& estimate(const Vec& y, const CRef& v_d);
  const Vec& torque(const Vec& y, const Vec& q_d, const CRef& v_d, const CRef& a_d);
  const Vec& actuate(long k, RunOut& out);
  // q̂ ← q̂ ⊕ δ over one period: δ = h q̂̇ (Euler, dirty derivative) or, for the exact rule,
  // q_d ⊖ q_next + G e (e = y ⊖ q̂ from the last estimate()).
  void advance(const Vec& q_d, const Vec& q_next);
  void joint_torque(const Vec& v, const Vec& tau);
  void rk4(const Vec& tau, double dt);
  bool inside() const;

  const Models& models_;
  const LoopSpec& spec_;
  pinocchio::Data pdata_, cdata_;
  Eigen::Index nv_, nq_;
  Vec neutral_;
  bool flat_p_, flat_c_, flat_o_;
  Gain L1_, K1_, L_, G_;
  double c_u_;
  Delay sensor_line_, actuator_line_;
  Vec theta_, meas_, e_, v_hat_, z1_, v_r_, s_, u_, w_, tau_, last_, arg1_, arg2_, dx_, step_, total_;
  Vec a1_, a2_, a3_, a4_, v2_, v3_, v4_, tau_net_, zero_, tmp_, x_, v_, delta_, theta_rec_;
  Vec q_meas_, q_stage_, q_, state_, next_, q_d_, q_next_, th_, s_tan_, delayed_, y_prev_;
  long k_prev_ = -1;
};

// y_k: the encoder's reading of q at sample k (quantised, noisy, delayed), or q itself.
const Vec& Period::measure(const Vec& q, const double* noise, long k, RunOut& out) {
  if (!spec_.has_sensor) return q;
  diff(models_.plant, flat_p_, neutral_, q, theta_);
  if (noise != nullptr) {
    meas_ = theta_ + Eigen::Map<const Vec>(noise + k * nv_, nv_);
  } else {
    meas_ = theta_;
  }
  for (Eigen::Index j = 0; j < nv_; ++j) {
    const double r = spec_.resolution[j];
    if (r > 0) meas_[j] = r * std::nearbyint(meas_[j] / r);  // round half to even, as numpy
  }
  out.sensor_max_error = std::max(out.sensor_max_error, (meas_ - theta_).cwiseAbs().maxCoeff());
  delayed_ = sensor_line_.push(k, meas_);
  integ(models_.plant, flat_p_, neutral_, delayed_, q_meas_);
  return q_meas_;
}

// q̂̇_k (eq. 15 or the dirty derivative) from the observer state.
const Vec& Period::estimate(const Vec& y, const CRef& v_d) {
  diff(models_.obs, flat_o_, state_, y, e_);
  L_.apply(e_, v_hat_);
  if (spec_.observer != ObserverKind::DirtyDerivative) v_hat_ = v_d + v_hat_;
  return v_hat_;
}

// u_k of eq. (14).
const Vec& Period::torque(const Vec& y, const Vec& q_d, const CRef& v_d, const CRef& a_d) {
  const pinocchio::Model& cm = models_.ctrl;
  diff(cm, flat_c_, q_d, y, z1_);
  L1_.apply(z1_, tmp_);
  v_r_ = v_d - tmp_;
  s_ = v_hat_ - v_r_;
  if (spec_.form == Form::Rnea) {  // 2 rnea(q, u/√2, q̈_d/2) − rnea(q, s/2, 0)
    arg1_ = (v_hat_ + v_r_) * c_u_;
    arg2_ = 0.5 * a_d;
    u_ = 2.0 * pinocchio::rnea(cm, cdata_, CRef(y), CRef(arg1_), CRef(arg2_));
    arg1_ = 0.5 * s_;
    u_ -= pinocchio::rnea(cm, cdata_, CRef(y), CRef(arg1_), CRef(zero_));
  } else {
    pinocchio::crba(cm, cdata_, CRef(y));
    cdata_.M.triangularView<Eigen::StrictlyLower>() = cdata_.M.transpose().triangularView<Eigen::StrictlyLower>();
    pinocchio::computeCoriolisMatrix(cm, cdata_, CRef(y), CRef(v_hat_));
    pinocchio::computeGeneralizedGravity(cm, cdata_, CRef(y));
    u_.noalias() = cdata_.M * a_d;
    tmp_.noalias() = cdata_.C * v_r_;
    u_ += tmp_;
    u_ += cdata_.g;
  }
  u_ -= z1_;
  K1_.apply(s_, tmp_);
  u_ -= tmp_;
  return u_;
}

// τ_k: the command after the actuator's delay, rate limit and saturation.
const Vec& Period::actuate(long k, RunOut& out) {
  out.samples += 1;
  if (spec_.actuator_delay > 0) {
    w_ = actuator_line_.push(k, u_);
  } else {
    w_ = u_;
  }
  if (spec_.rate_step.size() > 0 && k > 0) {
    bool hit = false;
    for (Eigen::Index j = 0; j < nv_; ++j) {
      const double r = std::min(std::max(w_[j], last_[j] - spec_.rate_step[j]), last_[j] + spec_.rate_step[j]);
      hit = hit || r != w_[j];
      w_[j] = r;
    }
    out.rate_limited_samples += hit ? 1 : 0;
  }
  if (spec_.effort_limit.size() > 0) {
    long hits = 0;
    for (Eigen::Index j = 0; j < nv_; ++j) {
      const double lim = spec_.effort_limit[j];
      const double r = std::min(std::max(w_[j], -lim), lim);
      hits += r != w_[j] ? 1 : 0;
      w_[j] = r;
    }
    out.saturated_samples += hits > 0 ? 1 : 0;
    out.saturated_entries += hits;
  }
  last_ = w_;
  tau_ = w_;
  return tau_;
}

void Period::advance(const Vec& q_d, const Vec& q_next) {
  if (spec_.observer == ObserverKind::LinearExact) {
    diff(models_.obs, flat_o_, q_d, q_next, delta_);
    G_.apply(e_, tmp_);
    delta_ += tmp_;
  } else {
    delta_ = spec_.h * v_hat_;
  }
  integ(models_.obs, flat_o_, state_, delta_, next_);
  state_ = next_;
}

// What reaches the rigid body: τ − (b ⊙ q̇ + f_c ⊙ tanh(q̇ / v_s)) + τ_ext, into tau_net_.
void Period::joint_torque(const Vec& v, const Vec& tau) {
  if (spec_.has_friction) {
    tau_net_ = tau - (spec_.damping.cwiseProduct(v) +
                      spec_.coulomb.cwiseProduct((v / spec_.friction_scale).array().tanh().matrix()));
  } else {
    tau_net_ = tau;
  }
  if (spec_.disturbance.size() > 0) tau_net_ += spec_.disturbance;
}

// One classical RK4 step of the plant with τ held, in the tangent chart at q; x += dx.
void Period::rk4(const Vec& tau, double dt) {
  const pinocchio::Model& pm = models_.plant;
  const double hdt = 0.5 * dt, dt6 = dt / 6.0;
  joint_torque(v_, tau);
  a1_ = pinocchio::aba(pm, pdata_, CRef(q_), CRef(v_), CRef(tau_net_), pinocchio::Convention::WORLD);
  v2_ = v_ + hdt * a1_;
  step_ = hdt * v_;
  integ(pm, flat_p_, q_, step_, q_stage_);
  joint_torque(v2_, tau);
  a2_ = pinocchio::aba(pm, pdata_, CRef(q_stage_), CRef(v2_), CRef(tau_net_), pinocchio::Convention::WORLD);
  v3_ = v_ + hdt * a2_;
  step_ = hdt * v2_;
  integ(pm, flat_p_, q_, step_, q_stage_);
  joint_torque(v3_, tau);
  a3_ = pinocchio::aba(pm, pdata_, CRef(q_stage_), CRef(v3_), CRef(tau_net_), pinocchio::Convention::WORLD);
  v4_ = v_ + dt * a3_;
  step_ = dt * v3_;
  integ(pm, flat_p_, q_, step_, q_stage_);
  joint_torque(v4_, tau);
  a4_ = pinocchio::aba(pm, pdata_, CRef(q_stage_), CRef(v4_), CRef(tau_net_), pinocchio::Convention::WORLD);
  dx_ = dt6 * ((v_ + v4_) + 2.0 * (v2_ + v3_));
  integ(pm, flat_p_, q_, dx_, q_stage_);
  q_ = q_stage_;
  v_ = v_ + dt6 * ((a1_ + a4_) + 2.0 * (a2_ + a3_));
  x_ += dx_;
}

bool Period::inside() const {
  const double xb = 1e3 * std::max(1.0, spec_.velocity_bound);
  for (Eigen::Index j = 0; j < nv_; ++j)
    if (!(std::abs(v_[j]) <= spec_.velocity_bound) || !(std::abs(x_[j]) <= xb)) return false;
  return state_.allFinite();
}

void Period::run(const RunIn& in, RunOut& out) {
  const long n_steps = in.n_steps;
  set_gains(in.Lambda1, in.K1, in.L, in.G_exact);
  sensor_line_.reset(nv_, spec_.sensor_delay);
  actuator_line_.reset(nv_, spec_.actuator_delay);
  q_ = Eigen::Map<const Vec>(in.q0, nq_);
  v_ = Eigen::Map<const Vec>(in.v0, nv_);
  state_ = Eigen::Map<const Vec>(in.q_hat0, nq_);
  const Eigen::Map<const Vec> theta0(in.theta0, nv_);
  x_.setZero();
  last_.setZero();
  out.rows = 0;
  out.diverged_step = -1;
  const double h = spec_.h, dt = h / spec_.substeps;
  const ConstRowMap q_ref(in.q_ref, n_steps + 1, nq_), v_ref(in.v_ref, n_steps + 1, nv_),
      a_ref(in.a_ref, n_steps + 1, nv_);
  for (long k = 0; k <= n_steps; ++k) {
    const Vec& y = measure(q_, in.noise, k, out);
    q_d_ = q_ref.row(k).transpose();
    const Vec& q_d = q_d_;
    auto v_d = v_ref.row(k).transpose();
    auto a_d = a_ref.row(k).transpose();
    estimate(y, v_d);
    torque(y, q_d, v_d, a_d);
    const Vec& tau = actuate(k, out);
    if (k % spec_.every == 0) {
      const long r = out.rows++;
      theta_rec_ = theta0 + x_;
      RowMap(out.q, r + 1, nv_).row(r) = theta_rec_.transpose();
      RowMap(out.v, r + 1, nv_).row(r) = v_.transpose();
      RowMap(out.v_hat, r + 1, nv_).row(r) = v_hat_.transpose();
      RowMap(out.tau, r + 1, nv_).row(r) = tau.transpose();
      diff(models_.obs, flat_o_, state_, q_, delta_);  // q̂ in unwrapped coordinates: θ − (q ⊖ q̂)
      RowMap(out.q_hat, r + 1, nv_).row(r) = (theta_rec_ - delta_).transpose();
    }
    if (k == n_steps) break;
    if (spec_.observer == ObserverKind::LinearExact) q_next_ = q_ref.row(k + 1).transpose();
    advance(q_d, q_next_);
    for (int i = 0; i < spec_.substeps; ++i) rk4(tau, dt);
    if (!inside()) {
      out.diverged_step = k;
      break;
    }
  }
  Eigen::Map<Vec>(out.x_end, nv_) = x_;
  Eigen::Map<Vec>(out.v_end, nv_) = v_;
  Eigen::Map<Vec>(out.state_end, nq_) = state_;
}

void Period::online_step(long k, const Eigen::Map<const Vec>& q, const ConstRowMap& q_ref,
                         const ConstRowMap& v_ref, const ConstRowMap& a_ref, double* tau, double* v_hat,
                         double* q_hat) {
  for (long j = k_prev_; k_prev_ >= 0 && j < k; ++j) {  // the periods since the last sample
    q_d_ = q_ref.row(j).transpose();
    if (j > k_prev_) estimate(y_prev_, v_ref.row(j).transpose());  // a missed sample: y held
    if (spec_.observer == ObserverKind::LinearExact) q_next_ = q_ref.row(j + 1).transpose();
    advance(q_d_, q_next_);
  }
  y_prev_ = q;
  q_d_ = q_ref.row(k).transpose();
  estimate(y_prev_, v_ref.row(k).transpose());
  torque(y_prev_, q_d_, v_ref.row(k).transpose(), a_ref.row(k).transpose());
  k_prev_ = k;
  Eigen::Map<Vec>(tau, nv_) = u_;
  Eigen::Map<Vec>(v_hat, nv_) = v_hat_;
  Eigen::Map<Vec>(q_hat, nq_) = state_;
}

void Period::continuous_rhs(const Vec& q0, const Vec& q_hat0, const double* y, const double* th_d,
                            const double* v_d, const double* a_d, double* ydot) {
  const Eigen::Map<const Vec> x(y, nv_), v(y + nv_, nv_), s(y + 2 * nv_, nv_), th(th_d, nv_), vd(v_d, nv_),
      ad(a_d, nv_);
  x_ = x;
  s_tan_ = s;
  th_ = th;
  integ(models_.plant, flat_p_, q0, x_, q_);
  integ(models_.obs, flat_o_, q_hat0, s_tan_, state_);
  integ(models_.ctrl, flat_c_, neutral_, th_, q_d_);
  estimate(q_, vd);
  torque(q_, q_d_, vd, ad);
  if (spec_.effort_limit.size() > 0) u_ = u_.cwiseMax(-spec_.effort_limit).cwiseMin(spec_.effort_limit);
  v_ = v;
  joint_torque(v_, u_);
  Eigen::Map<Vec> out(ydot, 3 * nv_);
  out.head(nv_) = v;
  out.segment(nv_, nv_) = pinocchio::aba(models_.plant, pdata_, CRef(q_), CRef(v_), CRef(tau_net_), pinocchio::Convention::WORLD);
  out.tail(nv_) = v_hat_;
}

}  // namespace

bool is_vector_space(const pinocchio::Model& model) {
  if (model.nq != model.nv) return false;
  Vec q0(model.nq), q1(model.nq), v(model.nv), out(model.nq), d(model.nv);
  for (int trial = 0; trial < 3; ++trial) {  // fixed, non-round numbers: exact equality or not
    for (Eigen::Index i = 0; i < model.nq; ++i) {
      q0[i] = std::sin(1.7 * (i + 1) + trial) * 2.3;
      q1[i] = std::cos(0.9 * (i + 1) - trial) * 1.9;
      v[i] = std::sin(0.37 * (i + 1) * (trial + 2)) * 3.1;
    }
    pinocchio::integrate(model, q0, v, out);
    if (!(out.array() == (q0 + v).array()).all()) return false;
    pinocchio::difference(model, q0, q1, d);
    if (!(d.array() == (q1 - q0).array()).all()) return false;
  }
  return true;
}

struct ContinuousRhs::Impl {
  Impl(const Models& m, const LoopSpec& s, const Vec& q0_, const Vec& qh0) : spec(s), period(m, spec), q0(q0_), q_hat0(qh0) {}
  LoopSpec spec;
  Period period;
  Vec q0, q_hat0;
};

ContinuousRhs::ContinuousRhs(const Models& models, const LoopSpec& spec, const double* Lambda1, const double* K1,
                             const double* L, const Vec& q0, const Vec& q_hat0)
    : impl_(std::make_unique<Impl>(models, spec, q0, q_hat0)) {
  impl_->period.set_gains(Lambda1, K1, L, nullptr);
}

ContinuousRhs::~ContinuousRhs() = default;

void ContinuousRhs::eval(const double* y, const double* th_d, const double* v_d, const double* a_d, double* ydot) {
  impl_->period.continuous_rhs(impl_->q0, impl_->q_hat0, y, th_d, v_d, a_d, ydot);
}

struct OnlineStep::Impl {
  Impl(const Models& m, const LoopSpec& s, long n_, const double* q, const double* v, const double* a)
      : spec(s), period(m, spec), q_ref(q, n_, m.plant.nq), v_ref(v, n_, m.plant.nv), a_ref(a, n_, m.plant.nv),
        n(n_) {}
  LoopSpec spec;
  Period period;
  ConstRowMap q_ref, v_ref, a_ref;
  long n;
};

OnlineStep::OnlineStep(const Models& models, const LoopSpec& spec, const double* Lambda1, const double* K1,
                       const double* L, const double* G, long n, const double* q_ref, const double* v_ref,
                       const double* a_ref)
    : impl_(std::make_unique<Impl>(models, spec, n, q_ref, v_ref, a_ref)), nq_(models.plant.nq) {
  impl_->period.set_gains(Lambda1, K1, L, G);
}

OnlineStep::~OnlineStep() = default;

void OnlineStep::start(const double* q_hat0) { impl_->period.online_start(Eigen::Map<const Vec>(q_hat0, nq_)); }

void OnlineStep::step(long k, const double* q, double* tau, double* v_hat, double* q_hat) {
  if (k < 0 || k >= impl_->n) throw std::out_of_range("OnlineStep: sample index outside the reference grid");
  impl_->period.online_step(k, Eigen::Map<const Vec>(q, nq_), impl_->q_ref, impl_->v_ref, impl_->a_ref, tau, v_hat,
                            q_hat);
}

void run_sampled(const Models& models, const LoopSpec& spec, const RunIn& in, RunOut& out) {
  Period period(models, spec);
  period.run(in, out);
}

void run_batch(const Models& models, const LoopSpec& spec, const RunIn* in, RunOut* out, long n_runs, int threads) {
  std::atomic<long> next{0};
  auto work = [&]() {
    Period period(models, spec);
    for (long i = next++; i < n_runs; i = next++) period.run(in[i], out[i]);
  };
  const int n = std::max(1, static_cast<int>(std::min<long>(threads, n_runs)));
  std::vector<std::thread> pool;
  for (int i = 1; i < n; ++i) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
}

double floor_seconds(const Models& models, const Vec& q, const Vec& v, const Vec& tau, long n) {
  const pinocchio::Model& pm = models.plant;
  pinocchio::Data data(pm);
  Vec acc = Vec::Zero(pm.nv), vv = v;
  const auto t0 = std::chrono::steady_clock::now();
  for (long i = 0; i < n; ++i) {
    for (int j = 0; j < 4; ++j) acc += pinocchio::aba(pm, data, CRef(q), CRef(vv), CRef(tau), pinocchio::Convention::WORLD);
    for (int j = 0; j < 2; ++j) acc += pinocchio::rnea(pm, data, CRef(q), CRef(vv), CRef(tau));
    vv[0] = v[0] + 1e-300 * acc[0];  // keeps the calls from being hoisted out of the loop
  }
  const auto t1 = std::chrono::steady_clock::now();
  return std::chrono::duration<double>(t1 - t0).count() / static_cast<double>(n) + 0.0 * acc[0];
}

}  // namespace armtrack

// Python bindings of the compiled sample period (module _armtrack_native). All arrays are
// float64, C-contiguous, allocated by the caller (armtrack.simulation.native); inputs are read
// only (read-only views are fine), outputs are written in place.
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>

#include <pinocchio/config.hpp>
#include <stdexcept>
#include <string>
#include <vector>

#include "loop.hpp"

namespace nb = nanobind;
using namespace armtrack;

namespace {

using Array = nb::ndarray<double, nb::c_contig, nb::device::cpu>;
using InArray = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;

struct NativeModels {
  Models models;
};

struct NativeOnline {
  std::unique_ptr<OnlineStep> step;
  InArray q_ref, v_ref, a_ref;  // the reference the C++ side reads, kept alive here
  size_t nq = 0, nv = 0, n = 0;
};

struct NativeRhs {
  std::unique_ptr<ContinuousRhs> rhs;
  size_t nv = 0;
};


// The data pointer of `a` after checking it holds `size` numbers (nullptr for an empty array if allowed).
double* data(Array& a, size_t size, const char* name, bool optional = false) {
  if (optional && a.size() == 0) return nullptr;
  if (a.size() != size)
    throw std::invalid_argument(std::string(name) + ": expected " + std::to_string(size) + " numbers, got " +
                                std::to_string(a.size()));
  return a.data();
}

void check_models(const NativeModels& m) {
  const auto& p = m.models.plant;
  if (m.models.ctrl.nv != p.nv || m.models.obs.nv != p.nv || m.models.ctrl.nq != p.nq || m.models.obs.nq != p.nq)
    throw std::invalid_argument("controller, observer and plant models have different joints");
}

void check_spec(const LoopSpec& s, Eigen::Index nv) {
  auto sized = [nv](const Vec& x, bool optional) { return (optional && x.size() == 0) || x.size() == nv; };
  if (!(s.h > 0 && s.substeps >= 1 && s.every >= 1 && s.sensor_delay >= 0 && s.actuator_delay >= 0))
    throw std::invalid_argument("LoopSpec: h > 0, substeps ≥ 1, every ≥ 1 and delays ≥ 0 are required");
  if (!(sized(s.damping, !s.has_friction) && sized(s.coulomb, !s.has_friction) && sized(s.disturbance, true) &&
        sized(s.resolution, !s.has_sensor) && sized(s.effort_limit, true) && sized(s.rate_step, true)))
    throw std::invalid_argument("LoopSpec: a per-joint vector has the wrong size");
}

// A read-only input's data pointer after checking it holds `size` numbers (nullptr for an empty
// array if allowed).
const double* in_data(const InArray& a, size_t size, const char* name, bool optional = false) {
  if (optional && a.size() == 0) return nullptr;
  if (a.size() != size)
    throw std::invalid_argument(std::string(name) + ": expected " + std::to_string(size) + " numbers, got " +
                                std::to_string(a.size()));
  return a.data();
}

// One run's pointers into row i of the batch arrays (or the single run's arrays, i = 0).
struct Arrays {
  InArray q_ref, v_ref, a_ref, noise, q0, v0, q_hat0, theta0, Lambda1, K1, L, G;
  Array q, v, q_hat, v_hat, tau, x_end, v_end, state_end;
};

void bind(const NativeModels& m, const LoopSpec& spec, Arrays& a, long n_runs, bool shared_ref, long n_steps,
          std::vector<RunIn>& in, std::vector<RunOut>& out) {
  const size_t nq = m.models.plant.nq, nv = m.models.plant.nv, n = n_runs, s = n_steps + 1;
  const size_t rows = n_steps / spec.every + 1, refs = shared_ref ? 1 : n;
  const double* q_ref = in_data(a.q_ref, refs * s * nq, "q_ref");
  const double* v_ref = in_data(a.v_ref, refs * s * nv, "v_ref");
  const double* a_ref = in_data(a.a_ref, refs * s * nv, "a_ref");
  const double* noise = in_data(a.noise, s * nv, "noise", true);
  const double *q0 = in_data(a.q0, n * nq, "q0"), *v0 = in_data(a.v0, n * nv, "v0");
  const double* qh0 = in_data(a.q_hat0, n * nq, "q_hat0");
  const double* th0 = in_data(a.theta0, n * nv, "theta0");
  const double *L1 = in_data(a.Lambda1, n * nv * nv, "Lambda1"), *K1 = in_data(a.K1, n * nv * nv, "K1");
  const double *L = in_data(a.L, n * nv * nv, "L"), *G = in_data(a.G, n * nv * nv, "G_exact", true);
  if (spec.observer == ObserverKind::LinearExact && G == nullptr)
    throw std::invalid_argument("the exact observer rule needs G_exact");
  double *oq = data(a.q, n * rows * nv, "q"), *ov = data(a.v, n * rows * nv, "v");
  double *oqh = data(a.q_hat, n * rows * nv, "q_hat"), *ovh = data(a.v_hat, n * rows * nv, "v_hat");
  double* otau = data(a.tau, n * rows * nv, "tau");
  double *xe = data(a.x_end, n * nv, "x_end"), *ve = data(a.v_end, n * nv, "v_end");
  double* se = data(a.state_end, n * nq, "state_end");
  in.resize(n);
  out.resize(n);
  for (size_t i = 0; i < n; ++i) {
    const size_t r = shared_ref ? 0 : i;
    RunIn& ri = in[i];
    ri.n_steps = n_steps;
    ri.q_ref = q_ref + r * s * nq;
    ri.v_ref = v_ref + r * s * nv;
    ri.a_ref = a_ref + r * s * nv;
    ri.noise = noise;
    ri.q0 = q0 + i * nq;
    ri.v0 = v0 + i * nv;
    ri.q_hat0 = qh0 + i * nq;
    ri.theta0 = th0 + i * nv;
    ri.Lambda1 = L1 + i * nv * nv;
    ri.K1 = K1 + i * nv * nv;
    ri.L = L + i * nv * nv;
    ri.G_exact = G == nullptr ? nullptr : G + i * nv * nv;
    RunOut& ro = out[i];
    ro.q = oq + i * rows * nv;
    ro.v = ov + i * rows * nv;
    ro.q_hat = oqh + i * rows * nv;
    ro.v_hat = ovh + i * rows * nv;
    ro.tau = otau + i * rows * nv;
    ro.x_end = xe + i * nv;
    ro.v_end = ve + i * nv;
    ro.state_end = se + i * nq;
  }
}

nb::dict counters(const std::vector<RunOut>& out) {
  nb::list rows, div, samples, sat, sat_e, rate, err;
  for (const RunOut& o : out) {
    rows.append(o.rows);
    div.append(o.diverged_step);
    samples.append(o.samples);
    sat.append(o.saturated_samples);
    sat_e.append(o.saturated_entries);
    rate.append(o.rate_limited_samples);
    err.append(o.sensor_max_error);
  }
  nb::dict d;
  d["rows"] = rows;
  d["diverged_step"] = div;
  d["samples"] = samples;
  d["saturated_samples"] = sat;
  d["saturated_entries"] = sat_e;
  d["rate_limited_samples"] = rate;
  d["sensor_max_error"] = err;
  return d;
}

nb::dict run(const NativeModels& m, const LoopSpec& spec, long n_runs, bool shared_ref, long n_steps, Arrays a,
             int threads) {
  check_models(m);
  check_spec(spec, m.models.plant.nv);
  if (n_runs < 1 || n_steps < 0) throw std::invalid_argument("n_runs ≥ 1 and n_steps ≥ 0 are required");
  std::vector<RunIn> in;
  std::vector<RunOut> out;
  bind(m, spec, a, n_runs, shared_ref, n_steps, in, out);
  {
    nb::gil_scoped_release release;
    run_batch(m.models, spec, in.data(), out.data(), n_runs, threads);
  }
  return counters(out);
}

}  // namespace

NB_MODULE(_armtrack_native, mod) {
  mod.doc() = "armtrack's compiled sample period (Pinocchio C++); see armtrack.simulation.native";
  mod.attr("PINOCCHIO_VERSION") = PINOCCHIO_VERSION;
  // Trackers (and their models) held by a driver's callback may still be alive when the
  // interpreter exits; that is not a leak worth a message on every exit.
  nb::set_leak_warnings(false);
  nb::class_<NativeModels>(mod, "Models")
      .def("__init__",
           [](NativeModels* self, const std::string& plant, const std::string& ctrl, const std::string& obs) {
             new (self) NativeModels{load_models(plant, ctrl, obs)};
           },
           nb::arg("plant"), nb::arg("controller"), nb::arg("observer"))
      .def_prop_ro("nq", [](const NativeModels& m) { return m.models.plant.nq; })
      .def_prop_ro("nv", [](const NativeModels& m) { return m.models.plant.nv; });
  nb::class_<LoopSpec>(mod, "LoopSpec")
      .def(nb::init<>())
      .def_prop_rw("form", [](const LoopSpec& s) { return static_cast<int>(s.form); },
                   [](LoopSpec& s, int f) {
                     if (f < 0 || f > 1) throw std::invalid_argument("form: 0 (matrix) or 1 (rnea)");
                     s.form = static_cast<Form>(f);
                   })
      .def_prop_rw("observer", [](const LoopSpec& s) { return static_cast<int>(s.observer); },
                   [](LoopSpec& s, int f) {
                     if (f < 0 || f > 2) throw std::invalid_argument("observer: 0 (euler), 1 (exact), 2 (dirty)");
                     s.observer = static_cast<ObserverKind>(f);
                   })
      .def_rw("has_friction", &LoopSpec::has_friction)
      .def_rw("damping", &LoopSpec::damping)
      .def_rw("coulomb", &LoopSpec::coulomb)
      .def_rw("friction_scale", &LoopSpec::friction_scale)
      .def_rw("disturbance", &LoopSpec::disturbance)
      .def_rw("has_sensor", &LoopSpec::has_sensor)
      .def_rw("resolution", &LoopSpec::resolution)
      .def_rw("sensor_delay", &LoopSpec::sensor_delay)
      .def_rw("effort_limit", &LoopSpec::effort_limit)
      .def_rw("rate_step", &LoopSpec::rate_step)
      .def_rw("actuator_delay", &LoopSpec::actuator_delay)
      .def_rw("h", &LoopSpec::h)
      .def_rw("substeps", &LoopSpec::substeps)
      .def_rw("every", &LoopSpec::every)
      .def_rw("velocity_bound", &LoopSpec::velocity_bound);
  mod.def(
      "run",
      [](const NativeModels& m, const LoopSpec& spec, long n_runs, bool shared_ref, long n_steps, InArray q_ref,
         InArray v_ref, InArray a_ref, InArray noise, InArray q0, InArray v0, InArray q_hat0, InArray theta0,
         InArray Lambda1, InArray K1, InArray L, InArray G, Array q, Array v, Array q_hat, Array v_hat, Array tau, Array x_end,
         Array v_end, Array state_end, int threads) {
        Arrays a{q_ref, v_ref, a_ref, noise, q0,    v0,     q_hat0, theta0, Lambda1,  K1,        L,
                 G,     q,     v,     q_hat, v_hat, tau, x_end,  v_end,  state_end};
        return run(m, spec, n_runs, shared_ref, n_steps, a, threads);
      },
      nb::arg("models"), nb::arg("spec"), nb::arg("n_runs"), nb::arg("shared_ref"), nb::arg("n_steps"),
      nb::arg("q_ref"), nb::arg("v_ref"), nb::arg("a_ref"), nb::arg("noise"), nb::arg("q0"), nb::arg("v0"),
      nb::arg("q_hat0"), nb::arg("theta0"), nb::arg("Lambda1"), nb::arg("K1"), nb::arg("L"), nb::arg("G_exact"),
      nb::arg("q"), nb::arg("v"), nb::arg("q_hat"), nb::arg("v_hat"), nb::arg("tau"), nb::arg("x_end"),
      nb::arg("v_end"), nb::arg("state_end"), nb::arg("threads"),
      "Runs n_runs sampled loops (one per thread at a time) and writes the recorded rows into q, v, q_hat, "
      "v_hat, tau ((n_runs, rows, nv)); returns the per-run counters.");
  nb::class_<NativeOnline>(mod, "OnlineStep")
      .def("__init__",
           [](NativeOnline* self, const NativeModels& m, const LoopSpec& spec, InArray Lambda1, InArray K1, InArray L,
              InArray G, InArray q_ref, InArray v_ref, InArray a_ref) {
             check_models(m);
             check_spec(spec, m.models.plant.nv);
             const size_t nq = m.models.plant.nq, nv = m.models.plant.nv;
             const size_t n = v_ref.ndim() > 0 ? v_ref.shape(0) : 0;
             if (n == 0) throw std::invalid_argument("OnlineStep: an empty reference grid");
             if (spec.observer == ObserverKind::LinearExact && G.size() == 0)
               throw std::invalid_argument("the exact observer rule needs G_exact");
             auto* st = new OnlineStep(m.models, spec, in_data(Lambda1, nv * nv, "Lambda1"), in_data(K1, nv * nv, "K1"),
                                       in_data(L, nv * nv, "L"), in_data(G, nv * nv, "G_exact", true),
                                       static_cast<long>(n), in_data(q_ref, n * nq, "q_ref"),
                                       in_data(v_ref, n * nv, "v_ref"), in_data(a_ref, n * nv, "a_ref"));
             new (self) NativeOnline{std::unique_ptr<OnlineStep>(st), q_ref, v_ref, a_ref, nq, nv, n};
           },
           nb::keep_alive<1, 2>(), nb::arg("models"), nb::arg("spec"), nb::arg("Lambda1"), nb::arg("K1"),
           nb::arg("L"), nb::arg("G_exact"), nb::arg("q_ref"), nb::arg("v_ref"), nb::arg("a_ref"))
      .def(
          "start", [](NativeOnline& o, InArray q_hat0) { o.step->start(in_data(q_hat0, o.nq, "q_hat0")); },
          nb::arg("q_hat0"), "Sets q̂(t0) and forgets the previous samples.")
      .def(
          "step",
          [](NativeOnline& o, long k, InArray q, Array tau, Array v_hat, Array q_hat) {
            o.step->step(k, in_data(q, o.nq, "q"), data(tau, o.nv, "tau"), data(v_hat, o.nv, "v_hat"),
                         data(q_hat, o.nq, "q_hat"));
          },
          nb::arg("k"), nb::arg("q"), nb::arg("tau"), nb::arg("v_hat"), nb::arg("q_hat"),
          "Sample k: writes u_k into tau, q̂̇_k into v_hat and the observer's q̂ into q_hat.");
  nb::class_<NativeRhs>(mod, "ContinuousRhs")
      .def("__init__",
           [](NativeRhs* self, const NativeModels& m, const LoopSpec& spec, InArray Lambda1, InArray K1, InArray L,
              const Vec& q0, const Vec& q_hat0) {
             check_models(m);
             check_spec(spec, m.models.plant.nv);
             const size_t nv = m.models.plant.nv, nq = m.models.plant.nq;
             if (static_cast<size_t>(q0.size()) != nq || static_cast<size_t>(q_hat0.size()) != nq)
               throw std::invalid_argument("q0 and q_hat0: expected " + std::to_string(nq) + " numbers");
             new (self) NativeRhs{std::make_unique<ContinuousRhs>(m.models, spec, in_data(Lambda1, nv * nv, "Lambda1"),
                                                                  in_data(K1, nv * nv, "K1"), in_data(L, nv * nv, "L"),
                                                                  q0, q_hat0),
                                  nv};
           },
           nb::keep_alive<1, 2>(), nb::arg("models"), nb::arg("spec"), nb::arg("Lambda1"), nb::arg("K1"),
           nb::arg("L"), nb::arg("q0"), nb::arg("q_hat0"))
      .def(
          "__call__",
          [](NativeRhs& r, InArray y, InArray th_d, InArray v_d, InArray a_d) {
            const size_t nv = r.nv;
            Vec out(3 * nv);
            r.rhs->eval(in_data(y, 3 * nv, "y"), in_data(th_d, nv, "theta_d"), in_data(v_d, nv, "v_d"),
                        in_data(a_d, nv, "a_d"), out.data());
            return out;
          },
          nb::arg("y"), nb::arg("theta_d"), nb::arg("v_d"), nb::arg("a_d"),
          "ẏ (3 nv) of the continuous closed loop at y = (x, q̇, s) and the reference at t.");
  mod.def(
      "floor_seconds",
      [](const NativeModels& m, const Vec& q, const Vec& v, const Vec& tau, long n) {
        nb::gil_scoped_release release;
        return floor_seconds(m.models, q, v, tau, n);
      },
      nb::arg("models"), nb::arg("q"), nb::arg("v"), nb::arg("tau"), nb::arg("n"),
      "Seconds per step of 4 ABA + 2 RNEA on the plant model (the floor of a sampled step).");
}

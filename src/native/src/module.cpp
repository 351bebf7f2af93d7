// Python bindings of the compiled sample period (module _armtrack_native): the parts' forms
// (forms.hpp) bound one-to-one, with the same field names as armtrack.parts.compiled, every
// field required at construction; the enums by name; the entry points of loop.hpp. All arrays
// are float64, C-contiguous, allocated by the caller (armtrack.simulation.native); inputs are
// read only (read-only views are fine), outputs are written in place.
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/variant.h>
#include <nanobind/stl/vector.h>

#include <pinocchio/config.hpp>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "loop.hpp"

namespace nb = nanobind;
using namespace armtrack;

namespace {

using Array = nb::ndarray<double, nb::c_contig, nb::device::cpu>;
using InArray = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;

template <class T, class M>
using Field = std::pair<const char*, M T::*>;

// A form bound with its fields: every field a required keyword of the constructor, readable
// and writable by name; FIELDS lists the names in order (no other attribute can be set).
template <class T, class... M>
void bind_form(nb::module_& mod, const char* name, const char* doc, Field<T, M>... fields) {
  nb::class_<T> cls(mod, name, doc);
  cls.def(
      "__init__", [](T* self, const M&... values) { new (self) T{values...}; }, nb::kw_only(),
      nb::arg(fields.first)...);
  (cls.def_rw(fields.first, fields.second), ...);
  cls.attr("FIELDS") = nb::make_tuple(nb::str(fields.first)...);
}

template <class T, class M>
Field<T, M> f(const char* name, M T::*member) {
  return {name, member};
}

// The enums, the model and the controllers' forms.
void bind_controller_forms(nb::module_& mod) {
  nb::enum_<TorqueForm>(mod, "TorqueForm", "BacksteppingController's form of eq. (14)'s model part")
      .value("matrix", TorqueForm::matrix)
      .value("rnea", TorqueForm::rnea);
  nb::enum_<Discretization>(mod, "Discretization", "LinearVelocityObserver's discrete-time rule")
      .value("euler", Discretization::euler)
      .value("exact", Discretization::exact);
  nb::class_<Model>(mod, "Model", "A Pinocchio model in C++, from pin.Model.saveToString()")
      .def(
          "__init__", [](Model* self, const std::string& text) { new (self) Model{load_model(text)}; },
          nb::arg("text"))
      .def_prop_ro("nq", [](const Model& m) { return m.model->nq; })
      .def_prop_ro("nv", [](const Model& m) { return m.model->nv; });
  bind_form(mod, "BacksteppingForm", "eq. (14)", f("model", &BacksteppingForm::model),
            f("form", &BacksteppingForm::form), f("Lambda1", &BacksteppingForm::Lambda1),
            f("K1", &BacksteppingForm::K1));
  bind_form(mod, "SlotineLiForm", "Slotine–Li", f("model", &SlotineLiForm::model),
            f("Lambda", &SlotineLiForm::Lambda), f("K_D", &SlotineLiForm::K_D));
  bind_form(mod, "ComputedTorqueForm", "computed torque", f("model", &ComputedTorqueForm::model),
            f("K_p", &ComputedTorqueForm::K_p), f("K_d", &ComputedTorqueForm::K_d));
  bind_form(mod, "PDGravityForm", "PD + gravity", f("model", &PDGravityForm::model),
            f("K_p", &PDGravityForm::K_p), f("K_d", &PDGravityForm::K_d));
  bind_form(mod, "DisturbanceObserverForm", "eq. (14) minus a momentum residual",
            f("model", &DisturbanceObserverForm::model), f("Lambda1", &DisturbanceObserverForm::Lambda1),
            f("K1", &DisturbanceObserverForm::K1), f("bandwidth", &DisturbanceObserverForm::bandwidth),
            f("compensate", &DisturbanceObserverForm::compensate), f("deadband", &DisturbanceObserverForm::deadband),
            f("fade_in", &DisturbanceObserverForm::fade_in));
  bind_form(mod, "IntegralBacksteppingForm", "eq. (14) with an integral of z1, conditional integration",
            f("model", &IntegralBacksteppingForm::model), f("Lambda1", &IntegralBacksteppingForm::Lambda1),
            f("K1", &IntegralBacksteppingForm::K1), f("Lambda_I", &IntegralBacksteppingForm::Lambda_I),
            f("limits", &IntegralBacksteppingForm::limits));
  bind_form(mod, "AdaptiveBacksteppingForm", "eq. (14) on parameters adapted through the regressor",
            f("model", &AdaptiveBacksteppingForm::model), f("Lambda1", &AdaptiveBacksteppingForm::Lambda1),
            f("K1", &AdaptiveBacksteppingForm::K1), f("friction", &AdaptiveBacksteppingForm::friction),
            f("friction_velocity", &AdaptiveBacksteppingForm::friction_velocity),
            f("nominal", &AdaptiveBacksteppingForm::nominal), f("rates", &AdaptiveBacksteppingForm::rates),
            f("floor", &AdaptiveBacksteppingForm::floor));
  bind_form(mod, "FrictionFeedforwardForm", "a law plus friction fed forward on the reference velocity",
            f("controller", &FrictionFeedforwardForm::controller), f("damping", &FrictionFeedforwardForm::damping),
            f("friction", &FrictionFeedforwardForm::friction),
            f("friction_velocity", &FrictionFeedforwardForm::friction_velocity));
  bind_form(mod, "TorqueLimitedForm", "a law behind effort limits", f("controller", &TorqueLimitedForm::controller),
            f("limits", &TorqueLimitedForm::limits));
}

// The observers', plant's, sensor's and actuator's forms and the loop's settings.
void bind_observer_forms(nb::module_& mod) {
  bind_form(mod, "LinearObserverForm", "eq. (15)", f("model", &LinearObserverForm::model),
            f("L_d", &LinearObserverForm::L_d), f("discretization", &LinearObserverForm::discretization),
            f("exact_gain", &LinearObserverForm::exact_gain));
  bind_form(mod, "DirtyDerivativeForm", "filtered difference", f("model", &DirtyDerivativeForm::model),
            f("bandwidth", &DirtyDerivativeForm::bandwidth));
  bind_form(mod, "BackwardDifferenceForm", "backward difference", f("model", &BackwardDifferenceForm::model),
            f("h", &BackwardDifferenceForm::h));
  bind_form(mod, "KalmanForm", "steady-state Kalman filter", f("model", &KalmanForm::model), f("h", &KalmanForm::h),
            f("K_q", &KalmanForm::K_q), f("K_v", &KalmanForm::K_v));
  bind_form(mod, "HighGainForm", "high-gain observer", f("model", &HighGainForm::model),
            f("epsilon", &HighGainForm::epsilon), f("alpha", &HighGainForm::alpha),
            f("transition", &HighGainForm::transition));
  bind_form(mod, "TrueVelocityForm", "the plant's velocity", f("model", &TrueVelocityForm::model));
  bind_form(mod, "ModelBasedForm", "model-based observer", f("model", &ModelBasedForm::model),
            f("L_p", &ModelBasedForm::L_p), f("L_v", &ModelBasedForm::L_v));
  bind_form(mod, "PinocchioPlantForm", "RK4 hold of ABA with friction", f("model", &PinocchioPlantForm::model),
            f("damping", &PinocchioPlantForm::damping), f("friction", &PinocchioPlantForm::friction),
            f("friction_velocity", &PinocchioPlantForm::friction_velocity),
            f("disturbance", &PinocchioPlantForm::disturbance));
  bind_form(mod, "EncoderForm", "quantisation and delay", f("resolution", &EncoderForm::resolution),
            f("delay", &EncoderForm::delay));
  bind_form(mod, "ActuatorForm", "delay, rate limit, saturation", f("limits", &ActuatorForm::limits),
            f("rate_limit", &ActuatorForm::rate_limit), f("delay", &ActuatorForm::delay));
  bind_form(mod, "LoopSettings", "the loop's own settings", f("h", &LoopSettings::h),
            f("substeps", &LoopSettings::substeps), f("every", &LoopSettings::every),
            f("velocity_bound", &LoopSettings::velocity_bound));
}

// "what: expected n numbers, got m" unless `a` holds `size` numbers (or none, where allowed).
template <class A>
auto ptr(A& a, size_t size, const char* name, bool optional = false) -> decltype(a.data()) {
  if (optional && a.size() == 0) return nullptr;
  if (a.size() != size)
    throw std::invalid_argument(std::string(name) + ": expected " + std::to_string(size) + " numbers, got " +
                                std::to_string(a.size()));
  return a.data();
}

void check_vec(const char* what, const std::optional<Vec>& x, Eigen::Index nv) {
  if (x && x->size() != nv)
    throw std::invalid_argument(std::string(what) + ": expected " + std::to_string(nv) + " numbers, got " +
                                std::to_string(x->size()));
}

// The setup of a loop, its sizes and settings checked (what was received, what was expected).
Setup make_setup(const Model& plant_model, const Model& ctrl, const Model& obs, const LoopSettings& settings) {
  const auto& p = *plant_model.model;
  for (const Model* m : {&ctrl, &obs})
    if (m->model->nv != p.nv || m->model->nq != p.nq)
      throw std::invalid_argument("controller, observer and plant models have different joints");
  if (!(settings.h > 0 && settings.substeps >= 1 && settings.every >= 1))
    throw std::invalid_argument("LoopSettings: h > 0, substeps ≥ 1 and every ≥ 1 are required");
  return Setup{plant_model.model, ctrl.model, obs.model, settings, std::nullopt, std::nullopt, std::nullopt};
}

void add_stages(Setup& s, const std::optional<PinocchioPlantForm>& plant, const std::optional<EncoderForm>& sensor,
                const std::optional<ActuatorForm>& actuator) {
  const Eigen::Index nv = s.plant_model->nv;
  if (plant) {
    check_vec("PinocchioPlantForm.damping", plant->damping, nv);
    check_vec("PinocchioPlantForm.friction", plant->friction, nv);
    check_vec("PinocchioPlantForm.disturbance", plant->disturbance, nv);
    if (!(plant->friction_velocity > 0)) throw std::invalid_argument("PinocchioPlantForm: friction_velocity > 0");
  }
  if (sensor) {
    check_vec("EncoderForm.resolution", sensor->resolution, nv);
    if (sensor->delay < 0) throw std::invalid_argument("EncoderForm: delay ≥ 0");
  }
  if (actuator) {
    check_vec("ActuatorForm.limits", actuator->limits, nv);
    check_vec("ActuatorForm.rate_limit", actuator->rate_limit, nv);
    if (actuator->delay < 0) throw std::invalid_argument("ActuatorForm: delay ≥ 0");
  }
  s.plant = plant;
  s.sensor = sensor;
  s.actuator = actuator;
}

// The per-run inputs and outputs of a batch, as views into the caller's arrays.
struct Arrays {
  InArray q_ref, v_ref, a_ref, noise, q0, v0, q_hat0, theta0;
  Array q, v, q_hat, v_hat, tau, x_end, v_end, state_end, residual, controller_state;
};

void bind_runs(const Setup& setup, Arrays& a, long n_runs, bool shared_ref, long n_steps,
               const std::vector<ControllerForm>& ctrls, const std::vector<ObserverForm>& obss,
               std::vector<RunIn>& in, std::vector<RunOut>& out) {
  const size_t nq = setup.plant_model->nq, nv = setup.plant_model->nv, n = n_runs, s = n_steps + 1;
  const size_t rows = n_steps / setup.settings.every + 1, refs = shared_ref ? 1 : n;
  if ((ctrls.size() != 1 && ctrls.size() != n) || (obss.size() != 1 && obss.size() != n))
    throw std::invalid_argument("controllers and observers: one form for all runs or one per run");
  const double *q_ref = ptr(a.q_ref, refs * s * nq, "q_ref"), *v_ref = ptr(a.v_ref, refs * s * nv, "v_ref");
  const double *a_ref = ptr(a.a_ref, refs * s * nv, "a_ref"), *noise = ptr(a.noise, s * nv, "noise", true);
  const double *q0 = ptr(a.q0, n * nq, "q0"), *v0 = ptr(a.v0, n * nv, "v0");
  const double *qh0 = ptr(a.q_hat0, n * nq, "q_hat0"), *th0 = ptr(a.theta0, n * nv, "theta0");
  double *oq = ptr(a.q, n * rows * nv, "q"), *ov = ptr(a.v, n * rows * nv, "v");
  double *oqh = ptr(a.q_hat, n * rows * nv, "q_hat"), *ovh = ptr(a.v_hat, n * rows * nv, "v_hat");
  double *otau = ptr(a.tau, n * rows * nv, "tau"), *se = ptr(a.state_end, n * (nq + nv), "state_end");
  double *xe = ptr(a.x_end, n * nv, "x_end"), *ve = ptr(a.v_end, n * nv, "v_end");
  double* res = ptr(a.residual, n * s * nv, "residual", true);
  const size_t p = static_cast<size_t>(controller_state_size(ctrls[0]));
  double* cs = ptr(a.controller_state, n * p, "controller_state", true);
  in.resize(n);
  out.resize(n);
  for (size_t i = 0; i < n; ++i) {
    const size_t r = shared_ref ? 0 : i;
    const ControllerForm& c = ctrls[ctrls.size() == 1 ? 0 : i];
    const ObserverForm& o = obss[obss.size() == 1 ? 0 : i];
    check_forms(setup, c, o, true);
    in[i] = RunIn{n_steps,       q_ref + r * s * nq, v_ref + r * s * nv, a_ref + r * s * nv, noise, q0 + i * nq,
                  v0 + i * nv,   qh0 + i * nq,       th0 + i * nv,       &c,                 &o};
    RunOut& ro = out[i];
    ro.q = oq + i * rows * nv;
    ro.v = ov + i * rows * nv;
    ro.q_hat = oqh + i * rows * nv;
    ro.v_hat = ovh + i * rows * nv;
    ro.tau = otau + i * rows * nv;
    ro.x_end = xe + i * nv;
    ro.v_end = ve + i * nv;
    ro.state_end = se + i * (nq + nv);
    ro.residual = res == nullptr ? nullptr : res + i * s * nv;
    ro.controller_state = cs == nullptr ? nullptr : cs + i * p;
  }
}

nb::dict counters(const std::vector<RunOut>& out) {
  nb::list rows, div, samples, sat, sat_e, rate, err, steps, events;
  for (const RunOut& o : out) {
    rows.append(o.rows);
    div.append(o.diverged_step);
    samples.append(o.samples);
    sat.append(o.saturated_samples);
    sat_e.append(o.saturated_entries);
    rate.append(o.rate_limited_samples);
    err.append(o.sensor_max_error);
    steps.append(o.controller_steps);
    events.append(o.controller_events);
  }
  nb::dict d;
  d["rows"] = rows;
  d["diverged_step"] = div;
  d["samples"] = samples;
  d["saturated_samples"] = sat;
  d["saturated_entries"] = sat_e;
  d["rate_limited_samples"] = rate;
  d["sensor_max_error"] = err;
  d["controller_steps"] = steps;
  d["controller_events"] = events;
  return d;
}

struct NativeOnline {
  std::unique_ptr<OnlineStep> step;
  InArray q_ref, v_ref, a_ref;  // the reference the C++ side reads, kept alive here
  size_t nq = 0, nv = 0, n = 0;
};

struct NativeRhs {
  std::unique_ptr<ContinuousRhs> rhs;
  size_t nv = 0, size = 0;
};

// run: many sampled loops.
void bind_run(nb::module_& mod) {
  mod.def(
      "run",
      [](const PinocchioPlantForm& plant, const std::vector<ControllerForm>& controllers,
         const std::vector<ObserverForm>& observers, const std::optional<EncoderForm>& sensor,
         const std::optional<ActuatorForm>& actuator, const LoopSettings& settings, long n_runs, bool shared_ref,
         long n_steps, InArray q_ref, InArray v_ref, InArray a_ref, InArray noise, InArray q0, InArray v0,
         InArray q_hat0, InArray theta0, Array q, Array v, Array q_hat, Array v_hat, Array tau, Array x_end,
         Array v_end, Array state_end, Array residual, Array controller_state, int threads) {
        if (n_runs < 1 || n_steps < 0) throw std::invalid_argument("n_runs ≥ 1 and n_steps ≥ 0 are required");
        if (controllers.empty() || observers.empty()) throw std::invalid_argument("no controller or observer form");
        Setup setup = make_setup(plant.model, model_of(controllers[0]), model_of(observers[0]), settings);
        add_stages(setup, plant, sensor, actuator);
        Arrays a{q_ref, v_ref,  a_ref, noise, q0,    v0,    q_hat0,    theta0,
                 q,     v,      q_hat, v_hat, tau,   x_end, v_end, state_end, residual, controller_state};
        std::vector<RunIn> in;
        std::vector<RunOut> out;
        bind_runs(setup, a, n_runs, shared_ref, n_steps, controllers, observers, in, out);
        {
          nb::gil_scoped_release release;
          run_batch(setup, in.data(), out.data(), n_runs, threads);
        }
        return counters(out);
      },
      nb::arg("plant"), nb::arg("controllers"), nb::arg("observers"), nb::arg("sensor").none(),
      nb::arg("actuator").none(), nb::arg("settings"), nb::arg("n_runs"), nb::arg("shared_ref"), nb::arg("n_steps"),
      nb::arg("q_ref"), nb::arg("v_ref"), nb::arg("a_ref"), nb::arg("noise"), nb::arg("q0"), nb::arg("v0"),
      nb::arg("q_hat0"), nb::arg("theta0"), nb::arg("q"), nb::arg("v"), nb::arg("q_hat"), nb::arg("v_hat"),
      nb::arg("tau"), nb::arg("x_end"), nb::arg("v_end"), nb::arg("state_end"), nb::arg("residual"),
      nb::arg("controller_state"), nb::arg("threads"),
      "Runs n_runs sampled loops (one per thread at a time; one controller and observer form for all runs or "
      "one per run) and writes the recorded rows into q, v, q_hat, v_hat, tau ((n_runs, rows, nv)) and, when "
      "residual is not empty, a disturbance observer's residual at every sample ((n_runs, n_steps + 1, nv)) "
      "and, when controller_state is not empty, a compensating controller's state after the run ((n_runs, "
      "its size): the integral, the adapted parameters); returns the per-run counters.");
}

// OnlineStep: the measurement half of the period for an outside clock.
void bind_online(nb::module_& mod) {
  nb::class_<NativeOnline>(mod, "OnlineStep")
      .def(
          "__init__",
          [](NativeOnline* self, const ControllerForm& ctrl, const ObserverForm& obs, double h, InArray q_ref,
             InArray v_ref, InArray a_ref) {
            const Setup setup = make_setup(model_of(ctrl), model_of(ctrl), model_of(obs), LoopSettings{h, 1, 1, 0.0});
            check_forms(setup, ctrl, obs, true);
            const size_t nq = setup.ctrl_model->nq, nv = setup.ctrl_model->nv;
            const size_t n = v_ref.ndim() > 0 ? v_ref.shape(0) : 0;
            if (n == 0) throw std::invalid_argument("OnlineStep: an empty reference grid");
            auto* st = new OnlineStep(setup, ctrl, obs, static_cast<long>(n), ptr(q_ref, n * nq, "q_ref"),
                                      ptr(v_ref, n * nv, "v_ref"), ptr(a_ref, n * nv, "a_ref"));
            new (self) NativeOnline{std::unique_ptr<OnlineStep>(st), q_ref, v_ref, a_ref, nq, nv, n};
          },
          nb::arg("controller"), nb::arg("observer"), nb::arg("h"), nb::arg("q_ref"), nb::arg("v_ref"),
          nb::arg("a_ref"))
      .def(
          "start", [](NativeOnline& o, InArray q_hat0) { o.step->start(ptr(q_hat0, o.nq, "q_hat0")); },
          nb::arg("q_hat0"), "Sets q̂(t0) and forgets the previous samples.")
      .def(
          "step",
          [](NativeOnline& o, long k, InArray q, Array tau, Array v_hat, Array q_hat) {
            o.step->step(k, ptr(q, o.nq, "q"), ptr(tau, o.nv, "tau"), ptr(v_hat, o.nv, "v_hat"),
                         ptr(q_hat, o.nq, "q_hat"));
          },
          nb::arg("k"), nb::arg("q"), nb::arg("tau"), nb::arg("v_hat"), nb::arg("q_hat"),
          "Sample k: writes u_k into tau, q̂̇_k into v_hat and the observer's q̂ into q_hat.");
}

// ContinuousRhs: the closed loop as an ODE's right-hand side.
void bind_continuous(nb::module_& mod) {
  nb::class_<NativeRhs>(mod, "ContinuousRhs")
      .def(
          "__init__",
          [](NativeRhs* self, const PinocchioPlantForm& plant, const ControllerForm& ctrl, const ObserverForm& obs,
             const std::optional<Vec>& limits, const Vec& q0, const Vec& q_hat0) {
            Setup setup = make_setup(plant.model, model_of(ctrl), model_of(obs), LoopSettings{1.0, 1, 1, 0.0});
            add_stages(setup, plant, std::nullopt, ActuatorForm{limits, std::nullopt, 0});
            check_forms(setup, ctrl, obs, false);
            const Eigen::Index nv = setup.plant_model->nv, nq = setup.plant_model->nq;
            if (q0.size() != nq || q_hat0.size() != nq)
              throw std::invalid_argument("q0 and q_hat0: expected " + std::to_string(nq) + " numbers");
            auto rhs = std::make_unique<ContinuousRhs>(setup, ctrl, obs, q0, q_hat0);
            const size_t size = static_cast<size_t>(2 * nv + rhs->tangent_size());
            new (self) NativeRhs{std::move(rhs), static_cast<size_t>(nv), size};
          },
          nb::arg("plant"), nb::arg("controller"), nb::arg("observer"), nb::arg("limits").none(), nb::arg("q0"),
          nb::arg("q_hat0"))
      .def_prop_ro("size", [](const NativeRhs& r) { return r.size; }, "the size of y: 2 nv + the observer's")
      .def(
          "__call__",
          [](NativeRhs& r, InArray y, InArray th_d, InArray v_d, InArray a_d) {
            Vec out(r.size);
            r.rhs->eval(ptr(y, r.size, "y"), ptr(th_d, r.nv, "theta_d"), ptr(v_d, r.nv, "v_d"),
                        ptr(a_d, r.nv, "a_d"), out.data());
            return out;
          },
          nb::arg("y"), nb::arg("theta_d"), nb::arg("v_d"), nb::arg("a_d"),
          "ẏ of the continuous closed loop at y = (x, q̇, s) and the reference at t.")
      .def(
          "record",
          [](NativeRhs& r, InArray Y, InArray th_d, InArray v_d, InArray a_d, const Vec& theta0, Array v_hat,
             Array tau, Array q_hat) {
            const size_t nv = r.nv, m = Y.ndim() > 0 ? Y.shape(0) : 0;
            if (static_cast<size_t>(theta0.size()) != nv) throw std::invalid_argument("theta0: expected nv numbers");
            const double *y = ptr(Y, m * r.size, "Y"), *th = ptr(th_d, m * nv, "theta_d");
            const double *vd = ptr(v_d, m * nv, "v_d"), *ad = ptr(a_d, m * nv, "a_d");
            double *vh = ptr(v_hat, m * nv, "v_hat"), *t = ptr(tau, m * nv, "tau"), *qh = ptr(q_hat, m * nv, "q_hat");
            for (size_t i = 0; i < m; ++i)
              r.rhs->record(y + i * r.size, th + i * nv, vd + i * nv, ad + i * nv, theta0, vh + i * nv, t + i * nv,
                            qh + i * nv);
          },
          nb::arg("Y"), nb::arg("theta_d"), nb::arg("v_d"), nb::arg("a_d"), nb::arg("theta0"), nb::arg("v_hat"),
          nb::arg("tau"), nb::arg("q_hat"),
          "At m recorded states Y (m, size) and the reference there: q̂̇, τ (clipped) and q̂ (unwrapped, "
          "θ0 + x − (q ⊖ q̂)) into v_hat, tau, q_hat (m, nv).");
}

void bind_floor(nb::module_& mod) {
  mod.def(
      "floor_seconds",
      [](const Model& m, const Vec& q, const Vec& v, const Vec& tau, long n) {
        nb::gil_scoped_release release;
        return floor_seconds(*m.model, q, v, tau, n);
      },
      nb::arg("model"), nb::arg("q"), nb::arg("v"), nb::arg("tau"), nb::arg("n"),
      "Seconds per step of 4 ABA + 2 RNEA on the model (the floor of a sampled step).");
}

}  // namespace

NB_MODULE(_armtrack_native, mod) {
  mod.doc() = "armtrack's compiled sample period (Pinocchio C++); see armtrack.simulation.native";
  mod.attr("PINOCCHIO_VERSION") = PINOCCHIO_VERSION;
  // Trackers (and their models) held by a driver's callback may still be alive when the
  // interpreter exits; that is not a leak worth a message on every exit.
  nb::set_leak_warnings(false);
  bind_controller_forms(mod);
  bind_observer_forms(mod);
  bind_run(mod);
  bind_online(mod);
  bind_continuous(mod);
  bind_floor(mod);
}

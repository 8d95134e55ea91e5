// imuarm._core: the report's EKF (core/ekf6) for Python, streaming and batch; a thin layer (convert, call, raise).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/array.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/tuple.h>

#include <array>
#include <cstdint>
#include <optional>
#include <tuple>
#include <type_traits>

#include "imuarm/ekf6.h"

namespace nb = nanobind;

namespace {

static_assert(std::is_same<imu_real, double>::value, "the extension is built with the double core");

using Vec3 = std::array<double, 3>;
using Vec6 = std::array<double, 6>;
using Rows3 = nb::ndarray<const double, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;
using Column = nb::ndarray<const double, nb::shape<-1>, nb::c_contig, nb::device::cpu>;
using Matrix6 = nb::ndarray<const double, nb::shape<6, 6>, nb::c_contig, nb::device::cpu>;

// A new NumPy array of the given shape that owns data (allocated with new[]).
template <typename T> nb::ndarray<nb::numpy, T> owned_array(T *data, std::initializer_list<size_t> shape) {
    nb::capsule owner(data, [](void *p) noexcept { delete[] static_cast<T *>(p); });
    return nb::ndarray<nb::numpy, T>(data, shape, owner);
}

template <typename T> nb::ndarray<nb::numpy, double> copy_array(const T *src, std::initializer_list<size_t> shape) {
    size_t n = 1;
    for (size_t s : shape) n *= s;
    double *out = new double[n];
    for (size_t i = 0; i < n; i++) out[i] = static_cast<double>(src[i]);
    return owned_array(out, shape);
}

ImuEkf6Settings make_settings(const Vec6 &r_diag, const Vec6 &q_diag, double declination, double margin) {
    ImuEkf6Settings s;
    for (size_t i = 0; i < 6; i++) {
        s.r_diag[i] = r_diag[i];
        s.q_diag[i] = q_diag[i];
    }
    s.mag_declination_rad = declination;
    s.gimbal_margin_rad = margin;
    if (!imu_ekf6_settings_valid(&s)) {
        throw nb::value_error(
            "invalid ekf6 settings: r_diag must be > 0 and q_diag >= 0 (all finite), mag_declination_rad finite, "
            "gimbal_margin_rad in (0, pi/2)");
    }
    return s;
}

struct Ekf6 {
    ImuEkf6 f;

    Ekf6(const Vec6 &r, const Vec6 &q, double decl, double margin) {
        ImuEkf6Settings s = make_settings(r, q, decl, margin);
        imu_ekf6_init(&f, &s);
    }

    void set_settings(const Vec6 &r, const Vec6 &q, double decl, double margin) {
        ImuEkf6Settings s = make_settings(r, q, decl, margin);
        imu_ekf6_set_settings(&f, &s);
    }

    uint32_t update(const Vec3 &gyr, const Vec3 &acc, const std::optional<Vec3> &mag, double dt_s) {
        return imu_ekf6_update(&f, gyr.data(), acc.data(), mag ? mag->data() : nullptr, dt_s);
    }

    uint32_t initialise(const Vec3 &gyr, const Vec3 &acc, const std::optional<Vec3> &mag) {
        return imu_ekf6_initialise(&f, gyr.data(), acc.data(), mag ? mag->data() : nullptr);
    }

    void set_state(const Vec3 &euler, const Vec3 &rates, std::optional<Matrix6> cov) {
        imu_ekf6_set_state(&f, euler.data(), rates.data(), cov ? cov->data() : nullptr);
    }

    // Batch: rows of gyr/acc/mag (mag None: 6D), dt per sample -> (quaternions (n, 4), status (n,)).
    nb::tuple run(Rows3 gyr, Rows3 acc, std::optional<Rows3> mag, Column dt_s) {
        size_t n = gyr.shape(0);
        if (acc.shape(0) != n || dt_s.shape(0) != n || (mag && mag->shape(0) != n)) {
            throw nb::value_error("ekf6 run: gyr, acc, mag and dt_s must have the same number of samples");
        }
        double *quat = new double[4 * n];
        uint32_t *status = new uint32_t[n];
        auto q_out = owned_array(quat, {n, 4});
        auto s_out = owned_array(status, {n});
        const double *m = mag ? mag->data() : nullptr;
        {
            nb::gil_scoped_release release;
            imu_ekf6_run(&f, n, gyr.data(), acc.data(), m, dt_s.data(), quat, status);
        }
        return nb::make_tuple(q_out, s_out);
    }

    nb::object euler() const {
        double e[3];
        imu_ekf6_get_euler(&f, e);
        return nb::cast(copy_array(e, {3}));
    }

    nb::object state() const {
        double x[6];
        imu_ekf6_get_state(&f, x);
        return nb::cast(copy_array(x, {6}));
    }

    nb::object quaternion() const {
        double q[4];
        imu_ekf6_get_quaternion(&f, q);
        return nb::cast(copy_array(q, {4}));
    }

    nb::object covariance() const {
        double p[36];
        imu_ekf6_get_covariance(&f, p);
        return nb::cast(copy_array(p, {6, 6}));
    }
};

nb::dict default_settings() {
    const ImuEkf6Settings &s = IMU_EKF6_SETTINGS_DEFAULT;
    nb::dict d;
    d["r_diag"] = Vec6{s.r_diag[0], s.r_diag[1], s.r_diag[2], s.r_diag[3], s.r_diag[4], s.r_diag[5]};
    d["q_diag"] = Vec6{s.q_diag[0], s.q_diag[1], s.q_diag[2], s.q_diag[3], s.q_diag[4], s.q_diag[5]};
    d["mag_declination_rad"] = s.mag_declination_rad;
    d["gimbal_margin_rad"] = s.gimbal_margin_rad;
    return d;
}

std::tuple<Vec3, bool> euler_rate(const Vec3 &euler, const Vec3 &omega, double cos_min) {
    Vec3 out;
    int clamped = imu_ekf6_euler_rate(euler.data(), omega.data(), cos_min, out.data());
    return {out, clamped != 0};
}

nb::ndarray<nb::numpy, double> euler_rate_jacobian(const Vec3 &euler, const Vec3 &omega, double cos_min) {
    double v[9];
    imu_ekf6_euler_rate_jacobian(euler.data(), omega.data(), cos_min, v);
    return copy_array(v, {3, 3});
}

std::tuple<double, double> measure_tilt(const Vec3 &acc) {
    double rp[2];
    imu_ekf6_measure_tilt(acc.data(), rp);
    return {rp[0], rp[1]};
}

std::array<double, 4> euler_to_quaternion(const Vec3 &euler) {
    std::array<double, 4> q;
    imu_ekf6_euler_to_quaternion(euler.data(), q.data());
    return q;
}

} // namespace

void register_ekf6(nb::module_ &m) {
    m.attr("EKF6_OK") = IMU_EKF6_OK;
    m.attr("EKF6_INITIALISED") = IMU_EKF6_INITIALISED;
    m.attr("EKF6_NO_MAG") = IMU_EKF6_NO_MAG;
    m.attr("EKF6_NEAR_GIMBAL_LOCK") = IMU_EKF6_NEAR_GIMBAL_LOCK;
    m.attr("EKF6_BAD_DT") = IMU_EKF6_BAD_DT;
    m.attr("EKF6_BAD_INPUT") = IMU_EKF6_BAD_INPUT;
    m.attr("EKF6_BAD_SETTINGS") = IMU_EKF6_BAD_SETTINGS;
    m.attr("EKF6_REJECTED") = IMU_EKF6_REJECTED;

    m.def("ekf6_default_settings", &default_settings, "IMU_EKF6_SETTINGS_DEFAULT as a dict.");
    m.def("ekf6_euler_rate", &euler_rate, nb::arg("euler"), nb::arg("omega"), nb::arg("cos_min"),
          "Eq. 2: (W(euler) omega, clamped) with |cos pitch| >= cos_min.");
    m.def("ekf6_euler_rate_jacobian", &euler_rate_jacobian, nb::arg("euler"), nb::arg("omega"), nb::arg("cos_min"),
          "Eq. 5: V = d(W omega)/d(euler), 3x3.");
    m.def("ekf6_measure_tilt", &measure_tilt, nb::arg("acc"), "(roll, pitch) [rad] of a gravity-only accelerometer.");
    m.def(
        "ekf6_measure_heading",
        [](const Vec3 &mag, double roll, double pitch, double decl) {
            return imu_ekf6_measure_heading(mag.data(), roll, pitch, decl);
        },
        nb::arg("mag"), nb::arg("roll"), nb::arg("pitch"), nb::arg("declination_rad"),
        "Yaw [rad] from mag de-rotated by roll and pitch (0: body x east).");
    m.def("ekf6_euler_to_quaternion", &euler_to_quaternion, nb::arg("euler"),
          "(w, x, y, z) body->earth of Z-Y-X Euler angles (roll, pitch, yaw).");
    m.def("ekf6_wrap_pi", &imu_ekf6_wrap_pi, nb::arg("x"), "x wrapped into (-pi, pi].");

    nb::class_<Ekf6>(m, "Ekf6", "The report's 6-state Euler EKF (core/ekf6.c); see imuarm.attitude.Ekf6.")
        .def(nb::init<const Vec6 &, const Vec6 &, double, double>(), nb::arg("r_diag"), nb::arg("q_diag"),
             nb::arg("mag_declination_rad"), nb::arg("gimbal_margin_rad"))
        .def("set_settings", &Ekf6::set_settings, nb::arg("r_diag"), nb::arg("q_diag"), nb::arg("mag_declination_rad"),
             nb::arg("gimbal_margin_rad"))
        .def("update", &Ekf6::update, nb::arg("gyr"), nb::arg("acc"), nb::arg("mag").none(), nb::arg("dt_s"),
             "One step (imu_ekf6_update); returns the status bits.")
        .def("initialise", &Ekf6::initialise, nb::arg("gyr"), nb::arg("acc"), nb::arg("mag").none())
        .def("set_state", &Ekf6::set_state, nb::arg("euler"), nb::arg("rates"), nb::arg("cov").none() = nb::none())
        .def("run", &Ekf6::run, nb::arg("gyr"), nb::arg("acc"), nb::arg("mag").none(), nb::arg("dt_s"),
             "Batch (imu_ekf6_run): (quaternions (n, 4), status (n,)).")
        .def_prop_ro("euler", &Ekf6::euler)
        .def_prop_ro("state", &Ekf6::state)
        .def_prop_ro("quaternion", &Ekf6::quaternion)
        .def_prop_ro("covariance", &Ekf6::covariance)
        .def_prop_ro("initialised", [](const Ekf6 &e) { return e.f.initialised != 0; });
}

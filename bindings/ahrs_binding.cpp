// imuarm._core: the improved filter (core/ahrs) for Python, streaming and batch; a thin layer (convert, call, raise).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/array.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <type_traits>

#include "imuarm/ahrs.h"

namespace nb = nanobind;

namespace {

static_assert(std::is_same<imu_real, double>::value, "the extension is built with the double core");

using Vec3 = std::array<double, 3>;
using Vec4 = std::array<double, 4>;
using Rows3 = nb::ndarray<const double, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;

// The real-valued fields of ImuAhrsSettings, in declaration order (mag_delay_auto is the one int).
#define IMU_AHRS_REAL_FIELDS(X)                                                                                        \
    X(tau_acc_s)                                                                                                       \
    X(tau_mag_s)                                                                                                       \
    X(gravity_m_s2)                                                                                                    \
    X(acc_rejection_m_s2)                                                                                              \
    X(rest_gyr_rad_s)                                                                                                  \
    X(rest_acc_m_s2)                                                                                                   \
    X(rest_min_s)                                                                                                      \
    X(rest_filter_tau_s)                                                                                               \
    X(bias_sigma_init_rad_s)                                                                                           \
    X(bias_drift_rad_s_sqrt_s)                                                                                         \
    X(bias_sigma_rest_rad_s_sqrt_s)                                                                                    \
    X(bias_sigma_motion_rad_s_sqrt_s)                                                                                  \
    X(bias_max_rad_s)                                                                                                  \
    X(mag_norm_rel)                                                                                                    \
    X(mag_dip_rad)                                                                                                     \
    X(mag_new_s)                                                                                                       \
    X(mag_new_min_gyr_rad_s)                                                                                           \
    X(mag_max_rejection_s)                                                                                             \
    X(mag_min_undisturbed_s)                                                                                           \
    X(mag_delay_s)                                                                                                     \
    X(mag_delay_max_s)                                                                                                 \
    X(mag_delay_memory_s)

nb::dict default_settings() {
    const ImuAhrsSettings &s = imu_ahrs_settings_default;
    nb::dict d;
#define X(name) d[#name] = s.name;
    IMU_AHRS_REAL_FIELDS(X)
#undef X
    d["mag_delay_auto"] = s.mag_delay_auto != 0;
    return d;
}

// ImuAhrsSettings from a dict holding every field (Python's AhrsSettings makes it); ValueError otherwise.
ImuAhrsSettings settings_from(const nb::dict &d) {
    ImuAhrsSettings s = imu_ahrs_settings_default;
    size_t n = 0;
#define X(name)                                                                                                        \
    if (d.contains(#name)) {                                                                                           \
        s.name = nb::cast<double>(d[#name]);                                                                           \
        n++;                                                                                                           \
    }
    IMU_AHRS_REAL_FIELDS(X)
#undef X
    if (d.contains("mag_delay_auto")) {
        s.mag_delay_auto = nb::cast<bool>(d["mag_delay_auto"]) ? 1 : 0;
        n++;
    }
    if (n != d.size()) {
        throw nb::value_error("ahrs settings: unknown key (see imuarm.attitude.AhrsSettings for the field names)");
    }
    if (!imu_ahrs_settings_valid(&s)) {
        throw nb::value_error("invalid ahrs settings: times, thresholds and sigmas must be finite and >= 0 (rest and "
                              "bias sigmas, gravity, mag thresholds and mag_delay_memory_s > 0), |mag_delay_s| <= "
                              "mag_delay_max_s");
    }
    return s;
}

template <typename T> nb::ndarray<nb::numpy, T> owned_array(T *data, std::initializer_list<size_t> shape) {
    nb::capsule owner(data, [](void *p) noexcept { delete[] static_cast<T *>(p); });
    return nb::ndarray<nb::numpy, T>(data, shape, owner);
}

size_t checked_rows(const Rows3 &gyr, const Rows3 &acc, const std::optional<Rows3> &mag, double dt_s) {
    size_t n = gyr.shape(0);
    if (acc.shape(0) != n || (mag && mag->shape(0) != n)) {
        throw nb::value_error("ahrs batch: gyr, acc and mag must have the same number of rows");
    }
    if (!(dt_s > 0.0) || dt_s > 1e30) throw nb::value_error("ahrs batch: dt_s must be a finite period > 0");
    return n;
}

struct Ahrs {
    ImuAhrs f;

    explicit Ahrs(const nb::dict &settings) {
        ImuAhrsSettings s = settings_from(settings);
        imu_ahrs_init(&f, &s);
    }

    void set_settings(const nb::dict &settings) {
        ImuAhrsSettings s = settings_from(settings);
        imu_ahrs_set_settings(&f, &s);
    }

    void update(const Vec3 &gyr, const std::optional<Vec3> &acc, const std::optional<Vec3> &mag, double dt_s) {
        imu_ahrs_update(&f, gyr.data(), acc ? acc->data() : nullptr, mag ? mag->data() : nullptr, dt_s);
    }

    // (quaternions (n, 4), status (n,), bias (n, 3)) after each sample.
    nb::tuple batch(Rows3 gyr, Rows3 acc, std::optional<Rows3> mag, double dt_s) {
        size_t n = checked_rows(gyr, acc, mag, dt_s);
        double *quat = new double[4 * n];
        auto q_out = owned_array(quat, {n, 4});
        uint8_t *status = new uint8_t[n];
        auto s_out = owned_array(status, {n});
        double *bias = new double[3 * n];
        auto b_out = owned_array(bias, {n, 3});
        const double *m = mag ? mag->data() : nullptr;
        {
            nb::gil_scoped_release release;
            imu_ahrs_batch(&f, gyr.data(), acc.data(), m, n, dt_s, quat, status, bias);
        }
        return nb::make_tuple(q_out, s_out, b_out);
    }

    Vec4 quaternion(bool six_d) const {
        Vec4 q;
        if (six_d) {
            imu_ahrs_get_quaternion_6d(&f, q.data());
        } else {
            imu_ahrs_get_quaternion(&f, q.data());
        }
        return q;
    }

    Vec3 bias() const {
        Vec3 b;
        imu_ahrs_get_bias(&f, b.data());
        return b;
    }
};

nb::ndarray<nb::numpy, double> batch_offline(Rows3 gyr, Rows3 acc, std::optional<Rows3> mag, double dt_s,
                                             const nb::dict &settings) {
    ImuAhrsSettings s = settings_from(settings);
    size_t n = checked_rows(gyr, acc, mag, dt_s);
    double *quat = new double[4 * n];
    auto q_out = owned_array(quat, {n, 4});
    const double *m = mag ? mag->data() : nullptr;
    {
        nb::gil_scoped_release release;
        imu_ahrs_batch_offline(&s, gyr.data(), acc.data(), m, n, dt_s, quat);
    }
    return q_out;
}

} // namespace

void register_ahrs(nb::module_ &m) {
    m.attr("AHRS_INITIALISING") = IMU_AHRS_INITIALISING;
    m.attr("AHRS_AT_REST") = IMU_AHRS_AT_REST;
    m.attr("AHRS_MAG_DISTURBED") = IMU_AHRS_MAG_DISTURBED;
    m.attr("AHRS_ACC_REJECTED") = IMU_AHRS_ACC_REJECTED;
    m.def("ahrs_default_settings", &default_settings, "imu_ahrs_settings_default as a dict.");
    m.def(
        "ahrs_check_settings", [](const nb::dict &d) { settings_from(d); }, nb::arg("settings"),
        "ValueError unless the dict holds valid ImuAhrsSettings fields (imu_ahrs_settings_valid).");
    m.def("ahrs_batch_offline", &batch_offline, nb::arg("gyr"), nb::arg("acc"), nb::arg("mag").none(), nb::arg("dt_s"),
          nb::arg("settings"), "Offline estimate (imu_ahrs_batch_offline): quaternions (n, 4).");

    nb::class_<Ahrs>(m, "Ahrs", "The improved filter (core/ahrs.c); see imuarm.attitude.Ahrs.")
        .def(nb::init<const nb::dict &>(), nb::arg("settings"))
        .def("set_settings", &Ahrs::set_settings, nb::arg("settings"))
        .def("reset", [](Ahrs &a) { imu_ahrs_reset(&a.f); })
        .def("update", &Ahrs::update, nb::arg("gyr"), nb::arg("acc").none(), nb::arg("mag").none(), nb::arg("dt_s"),
             "imu_ahrs_update: gyro over dt_s, then acc and mag when given.")
        .def(
            "update_gyr", [](Ahrs &a, const Vec3 &g, double dt) { imu_ahrs_update_gyr(&a.f, g.data(), dt); },
            nb::arg("gyr"), nb::arg("dt_s"))
        .def(
            "update_acc", [](Ahrs &a, const Vec3 &v) { imu_ahrs_update_acc(&a.f, v.data()); }, nb::arg("acc"))
        .def(
            "update_mag", [](Ahrs &a, const Vec3 &v) { imu_ahrs_update_mag(&a.f, v.data()); }, nb::arg("mag"))
        .def("batch", &Ahrs::batch, nb::arg("gyr"), nb::arg("acc"), nb::arg("mag").none(), nb::arg("dt_s"),
             "imu_ahrs_batch: (quaternions (n, 4), status (n,), bias (n, 3)); NaN rows of acc/mag are skipped.")
        .def("quaternion", &Ahrs::quaternion, nb::arg("six_d") = false)
        .def("bias", &Ahrs::bias)
        .def(
            "set_bias", [](Ahrs &a, const Vec3 &b, double sigma) { imu_ahrs_set_bias(&a.f, b.data(), sigma); },
            nb::arg("bias"), nb::arg("sigma_rad_s"))
        .def_prop_ro("status", [](const Ahrs &a) { return imu_ahrs_get_status(&a.f); })
        .def_prop_ro("bias_sigma", [](const Ahrs &a) { return imu_ahrs_get_bias_sigma(&a.f); })
        .def_prop_ro("mag_delay_s", [](const Ahrs &a) { return imu_ahrs_get_mag_delay(&a.f); });
}

// imuarm._core: the per-sample calibration (core/calib) for Python's hot path; arguments read straight from the
// tuples of ints a DeviceSample holds, results as fresh numpy (3,) float64 arrays (what Ahrs.update takes).
#include <nanobind/nanobind.h>
#include <nanobind/stl/array.h>
#include <nanobind/stl/optional.h>

#include <array>
#include <cstring>
#include <optional>
#include <string>

#include "imuarm/calib.h"
#include "imuarm/chips.h"

namespace nb = nanobind;

namespace {

using Vec3 = std::array<double, 3>;
using Mat3 = std::array<Vec3, 3>;

void copy3(const Vec3 &v, double out[3]) { std::memcpy(out, v.data(), sizeof(double) * 3); }

void copy33(const Mat3 &m, double out[3][3]) {
    for (size_t r = 0; r < 3; r++) copy3(m[r], out[r]);
}

// One number of a counts argument: int and float directly, anything else through __float__ / __index__.
double number(PyObject *o, const char *name) {
    double v;
    if (PyFloat_CheckExact(o)) return PyFloat_AS_DOUBLE(o);
    v = PyLong_CheckExact(o) ? PyLong_AsDouble(o) : PyFloat_AsDouble(o);
    if (v == -1.0 && PyErr_Occurred()) {
        PyErr_Clear();
        throw nb::type_error(
            (std::string(name) + ": expected numbers (raw counts), got " + nb::type_name(nb::handle(o).type()).c_str())
                .c_str());
    }
    return v;
}

std::string shape_text(const Py_buffer &view) {
    std::string t = "(";
    for (int i = 0; i < view.ndim; i++) t += (i ? ", " : "") + std::to_string(view.shape[i]);
    return t + (view.ndim == 1 ? ",)" : ")");
}

// A float64 array of 3 (any stride) into out: true. false when o has no buffer or another element type (the
// caller reads it as a sequence then); ValueError for an array of another shape (N x 3 belongs to apply_counts).
bool read3_buffer(PyObject *o, const char *name, double out[3]) {
    Py_buffer view;
    if (!PyObject_CheckBuffer(o) || PyObject_GetBuffer(o, &view, PyBUF_RECORDS_RO) != 0) {
        PyErr_Clear();
        return false;
    }
    if (view.ndim != 1 || view.shape[0] != 3) {
        std::string shape = shape_text(view);
        PyBuffer_Release(&view);
        throw nb::value_error(
            (std::string(name) + ": expected 3 numbers (one sample of raw counts), got shape " + shape).c_str());
    }
    bool ok = view.format && std::strcmp(view.format, "d") == 0;
    if (ok) {
        const char *p = static_cast<const char *>(view.buf);
        for (size_t i = 0; i < 3; i++) std::memcpy(&out[i], p + static_cast<Py_ssize_t>(i) * view.strides[0], 8);
    }
    PyBuffer_Release(&view);
    return ok;
}

// 3 numbers: a tuple or list (the fast path), a float64 array, or any other sequence of 3.
void read3(nb::handle h, const char *name, double out[3]) {
    PyObject *o = h.ptr();
    if ((PyTuple_CheckExact(o) || PyList_CheckExact(o)) && PySequence_Fast_GET_SIZE(o) == 3) {
        PyObject **items = PySequence_Fast_ITEMS(o);
        for (size_t i = 0; i < 3; i++) out[i] = number(items[i], name);
        return;
    }
    if (read3_buffer(o, name, out)) return;
    nb::object seq = nb::steal(PySequence_Fast(o, ""));
    if (!seq.is_valid() || PySequence_Fast_GET_SIZE(seq.ptr()) != 3) {
        PyErr_Clear();
        throw nb::value_error((std::string(name) + ": expected 3 numbers (one sample of raw counts)").c_str());
    }
    PyObject **items = PySequence_Fast_ITEMS(seq.ptr());
    for (size_t i = 0; i < 3; i++) out[i] = number(items[i], name);
}

struct Cal {
    ImuCal c;
    nb::object empty; // numpy.empty: the outputs are made by it and filled through the buffer protocol
    nb::object three; // its argument, the int 3

    Cal(double acc_scale, const Vec3 &acc_bias, const Mat3 &acc_correction, const Vec3 &acc_tempco, double acc_t_ref_c,
        double gyr_scale, const Vec3 &gyr_bias, const Mat3 &gyr_correction, const Vec3 &gyr_tempco, double gyr_t_ref_c,
        const Mat3 &gyr_g_sensitivity, std::optional<double> mag_scale, const std::optional<Vec3> &mag_hard_iron_ut,
        const std::optional<Mat3> &mag_correction, const std::optional<Mat3> &mount) {
        std::memset(&c, 0, sizeof c);
        c.acc.scale = acc_scale;
        copy3(acc_bias, c.acc.bias);
        copy33(acc_correction, c.acc.correction);
        copy3(acc_tempco, c.acc.tempco);
        c.acc.t_ref_c = acc_t_ref_c;
        c.gyr.scale = gyr_scale;
        copy3(gyr_bias, c.gyr.bias);
        copy33(gyr_correction, c.gyr.correction);
        copy3(gyr_tempco, c.gyr.tempco);
        c.gyr.t_ref_c = gyr_t_ref_c;
        copy33(gyr_g_sensitivity, c.g_sensitivity);
        bool m = mag_scale.has_value();
        if (m != mag_hard_iron_ut.has_value() || m != mag_correction.has_value()) {
            throw nb::value_error("Cal: give mag_scale, mag_hard_iron_ut and mag_correction together, or none of them");
        }
        if (mag_scale) {
            c.has_mag = 1;
            c.mag.scale = *mag_scale;
            copy3(*mag_hard_iron_ut, c.mag.hard_iron_ut);
            copy33(*mag_correction, c.mag.correction);
        }
        if (mount) {
            c.has_mount = 1;
            copy33(*mount, c.mount);
        }
        if (!imu_cal_valid(&c)) {
            throw nb::value_error("Cal: every number must be finite and the scales > 0 (build it with "
                                  "Calibration.sample_converter(), which takes a validated Calibration)");
        }
        empty = nb::module_::import_("numpy").attr("empty");
        three = nb::int_(3);
    }

    // A fresh numpy float64 (3,) array holding v.
    PyObject *vec3(const double v[3]) const {
        PyObject *args[2] = {nullptr, three.ptr()};
        PyObject *a = PyObject_Vectorcall(empty.ptr(), args + 1, 1 | PY_VECTORCALL_ARGUMENTS_OFFSET, nullptr);
        if (!a) throw nb::python_error();
        Py_buffer view;
        if (PyObject_GetBuffer(a, &view, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS) != 0) {
            Py_DECREF(a);
            throw nb::python_error();
        }
        std::memcpy(view.buf, v, sizeof(double) * 3);
        PyBuffer_Release(&view);
        return a;
    }

    nb::tuple apply(nb::handle acc_counts, nb::handle gyr_counts, nb::handle mag_counts, nb::handle temp_counts,
                    ImuCalFrame frame) const {
        double a[3], g[3], m[3], t, acc[3], gyr[3], mag[3];
        bool has_m = !mag_counts.is_none(), has_t = !temp_counts.is_none();
        read3(acc_counts, "acc_counts", a);
        read3(gyr_counts, "gyr_counts", g);
        if (has_m) read3(mag_counts, "mag_counts", m);
        if (has_t) t = number(temp_counts.ptr(), "temp_counts");
        if (imu_cal_apply(&c, a, g, has_m ? m : nullptr, has_t ? &t : nullptr, frame, acc, gyr, mag) != IMU_CAL_OK) {
            throw nb::value_error("mag_counts: this calibration has no magnetometer part (mag: null)");
        }
        nb::object oa = nb::steal(vec3(acc)), og = nb::steal(vec3(gyr));
        nb::object om = has_m ? nb::steal(vec3(mag)) : nb::none();
        return nb::make_tuple(oa, og, om);
    }
};

// The first part of the docstrings of apply and apply_sensor.
#define APPLY_DOC                                                                                                      \
    "One sample of raw counts (acc, gyr, mag: 3 numbers each, e.g. DeviceSample's tuples of ints; mag None: no "       \
    "magnetometer sample; temp: ITG-3200 TEMP_OUT, None: no temperature terms) -> (acc m/s^2, gyr rad/s, mag uT "      \
    "or None) as numpy (3,) float64 arrays"

// imuarm/chips.h as a dict, so that tests/test_chips_c.py can hold every compiled value against imuarm.chips.
nb::dict chips_constants() {
    static const int acc_st_min[3] = IMU_ADXL345_SELF_TEST_MIN_LSB, acc_st_max[3] = IMU_ADXL345_SELF_TEST_MAX_LSB;
    static const double g5843[8] = IMU_HMC5843_GAIN_LSB_PER_GA, g5883l[8] = IMU_HMC5883L_GAIN_LSB_PER_GA;
    auto list = [](const auto *v, size_t n) {
        nb::list l;
        for (size_t i = 0; i < n; i++) l.append(v[i]);
        return nb::tuple(l);
    };
    nb::dict d;
    d["IMU_STANDARD_GRAVITY_M_S2"] = IMU_STANDARD_GRAVITY_M_S2;
    d["IMU_UT_PER_GAUSS"] = IMU_UT_PER_GAUSS;
    d["IMU_PI"] = IMU_PI;
    d["IMU_ADXL345_LSB_PER_G"] = IMU_ADXL345_LSB_PER_G;
    d["IMU_ADXL345_SELF_TEST_MIN_LSB"] = list(acc_st_min, 3);
    d["IMU_ADXL345_SELF_TEST_MAX_LSB"] = list(acc_st_max, 3);
    d["IMU_ITG3200_LSB_PER_DEG_S"] = IMU_ITG3200_LSB_PER_DEG_S;
    d["IMU_ITG3200_TEMP_LSB_PER_C"] = IMU_ITG3200_TEMP_LSB_PER_C;
    d["IMU_ITG3200_TEMP_OFFSET_LSB"] = IMU_ITG3200_TEMP_OFFSET_LSB;
    d["IMU_ITG3200_TEMP_REFERENCE_C"] = IMU_ITG3200_TEMP_REFERENCE_C;
    d["IMU_HMC5843_GAIN_LSB_PER_GA"] = list(g5843, 8);
    d["IMU_HMC5883L_GAIN_LSB_PER_GA"] = list(g5883l, 8);
    d["IMU_HMC_SELF_TEST_MIN_LSB"] = IMU_HMC_SELF_TEST_MIN_LSB;
    d["IMU_HMC_SELF_TEST_MAX_LSB"] = IMU_HMC_SELF_TEST_MAX_LSB;
    d["IMU_ACC_M_S2_PER_LSB"] = IMU_ACC_M_S2_PER_LSB;
    d["IMU_GYR_RAD_S_PER_LSB"] = IMU_GYR_RAD_S_PER_LSB;
    return d;
}

} // namespace

void register_cal(nb::module_ &m) {
    m.attr("CHIPS") = chips_constants();
    m.def("cal_temp_counts_to_c", &imu_cal_temp_counts_to_c, nb::arg("temp_counts"),
          "ITG-3200 TEMP_OUT counts to degC (imu_cal_temp_counts_to_c).");

    nb::class_<Cal>(m, "Cal",
                    "The per-sample calibration (core/calib.c, imu_cal_apply), built once from a Calibration's "
                    "arrays; see imuarm.calibration.model.Calibration.sample_converter.")
        .def(nb::init<double, const Vec3 &, const Mat3 &, const Vec3 &, double, double, const Vec3 &, const Mat3 &,
                      const Vec3 &, double, const Mat3 &, std::optional<double>, const std::optional<Vec3> &,
                      const std::optional<Mat3> &, const std::optional<Mat3> &>(),
             nb::kw_only(), nb::arg("acc_scale"), nb::arg("acc_bias"), nb::arg("acc_correction"), nb::arg("acc_tempco"),
             nb::arg("acc_t_ref_c"), nb::arg("gyr_scale"), nb::arg("gyr_bias"), nb::arg("gyr_correction"),
             nb::arg("gyr_tempco"), nb::arg("gyr_t_ref_c"), nb::arg("gyr_g_sensitivity"),
             nb::arg("mag_scale").none() = nb::none(), nb::arg("mag_hard_iron_ut").none() = nb::none(),
             nb::arg("mag_correction").none() = nb::none(), nb::arg("mount").none() = nb::none(),
             "Scales per LSB (counts_to_si), biases, corrections K^-1 (mag: R K_m^-1), tempcos, T_ref, the gyro's "
             "G, and the mounting rotation (v_mount = mount v_sensor); mag_* and mount None: none.")
        .def(
            "apply",
            [](const Cal &c, nb::handle a, nb::handle g, nb::handle mg, nb::handle t) {
                return c.apply(a, g, mg, t, IMU_CAL_MOUNT_FRAME);
            },
            nb::arg("acc_counts"), nb::arg("gyr_counts"), nb::arg("mag_counts").none() = nb::none(),
            nb::arg("temp_counts").none() = nb::none(),
            APPLY_DOC ", in the mount (device body) frame: the sensor frame turned by the mounting rotation (the "
                      "sensor frame when there is none).")
        .def(
            "apply_sensor",
            [](const Cal &c, nb::handle a, nb::handle g, nb::handle mg, nb::handle t) {
                return c.apply(a, g, mg, t, IMU_CAL_SENSOR_FRAME);
            },
            nb::arg("acc_counts"), nb::arg("gyr_counts"), nb::arg("mag_counts").none() = nb::none(),
            nb::arg("temp_counts").none() = nb::none(),
            APPLY_DOC ", in the sensor (accelerometer) frame, as Calibration.apply_counts.")
        .def_prop_ro("has_mag", [](const Cal &c) { return c.c.has_mag != 0; })
        .def_prop_ro("has_mount", [](const Cal &c) { return c.c.has_mount != 0; });
}

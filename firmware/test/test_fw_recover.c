/* Tests of I2C bus recovery against the fake bus's model of a slave holding SDA low. */
#include "check.h"
#include "fw_rig.h"
#include "imu_hal_i2c.h"

static Rig rig;

static void a_slave_stuck_mid_byte_is_clocked_free_and_a_stop_is_sent(void) {
    unsigned pulses = 99u;
    uint8_t id = 0u;
    rig_init(&rig, 2, 0u);
    rig.gyr.base.stuck_bits = 5u;
    imu_emul_set_fault(&rig.gyr.base, IMU_EMUL_STUCK, 0u);
    CHECK_INT(imu_i2c_read_u8(&rig.bus, 0x68u, 0x00u, &id), IMU_I2C_TIMEOUT);
    CHECK_INT(rig.bus.sda_read(rig.bus.ctx), 0);
    CHECK_INT(imu_i2c_read_u8(&rig.bus, 0x53u, 0x00u, &id), IMU_I2C_TIMEOUT); /* the whole bus is blocked */
    CHECK_INT(imu_i2c_recover(&rig.bus, &pulses), IMU_I2C_OK);
    CHECK_INT(pulses, 5);
    CHECK_INT(rig.fake.stops, 1);
    CHECK_INT(rig.fake.controller_resets, 1);
    CHECK_INT(imu_i2c_read_u8(&rig.bus, 0x53u, 0x00u, &id), IMU_I2C_OK);
    CHECK_INT(id, 0xE5);
}

static void nine_pulses_free_a_slave_that_holds_for_a_whole_byte_and_ack(void) {
    unsigned pulses = 0u;
    rig_init(&rig, 2, 0u);
    rig.fake.sda_held = 9u;
    CHECK_INT(imu_i2c_recover(&rig.bus, &pulses), IMU_I2C_OK);
    CHECK_INT(pulses, 9);
}

static void a_dead_slave_is_reported_after_nine_pulses(void) {
    unsigned pulses = 0u;
    rig_init(&rig, 2, 0u);
    rig.fake.sda_held = 1000u;
    CHECK_INT(imu_i2c_recover(&rig.bus, &pulses), IMU_I2C_BUS_ERROR);
    CHECK_INT(pulses, IMU_I2C_RECOVERY_PULSES);
    CHECK_INT(rig.fake.stops, 0);
}

static void a_free_bus_gets_no_pulses_only_a_stop(void) {
    unsigned pulses = 99u;
    rig_init(&rig, 2, 0u);
    CHECK_INT(imu_i2c_recover(&rig.bus, &pulses), IMU_I2C_OK);
    CHECK_INT(pulses, 0);
    CHECK_INT(rig.fake.stops, 1);
}

int main(void) {
    check_run("a slave stuck mid-byte is clocked free and a STOP is sent",
              a_slave_stuck_mid_byte_is_clocked_free_and_a_stop_is_sent);
    check_run("nine pulses free a slave that holds for a whole byte and ACK",
              nine_pulses_free_a_slave_that_holds_for_a_whole_byte_and_ack);
    check_run("a dead slave is reported after nine pulses", a_dead_slave_is_reported_after_nine_pulses);
    check_run("a free bus gets no pulses, only a STOP", a_free_bus_gets_no_pulses_only_a_stop);
    return check_summary();
}

/* What every sensor driver returns: OK, a bus failure (ImuI2cStatus, negative) or a chip-level failure. */
#ifndef IMUARM_FW_DRIVER_H
#define IMUARM_FW_DRIVER_H

#include "imu_hal_i2c.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Driver results: 0 OK; IMU_I2C_* (-1..-4) when the bus failed; these when the chip answered wrongly. */
#define IMU_DRV_OK 0
#define IMU_DRV_ERR_ID (-10)     /* the identification register holds another value: wrong or no chip */
#define IMU_DRV_ERR_ARG (-11)    /* a setting the chip cannot do */
#define IMU_DRV_ERR_VERIFY (-12) /* a configuration register read back differently from what was written */

/** 1 for a failure of the bus itself (the app counts it as an I2C error), 0 otherwise. */
static inline int imu_drv_is_bus_error(int result) { return result <= IMU_I2C_NACK && result >= IMU_I2C_BAD_ARG; }

#ifdef __cplusplus
}
#endif

#endif /* IMUARM_FW_DRIVER_H */

// imureach band: two MPU-9250 IMUs (wrist at I2C 0x68, upper arm at 0x69, AD0 high) read at
// 60 Hz and streamed over USB serial, and optionally a third on the torso: then all three hang on
// a TCA9548A I2C multiplexer (0x70), band b on its channel b, the torso at 0x68. What answers at
// start decides: a torso IMU makes every frame a three-band one (framed version 2); without it the
// frames are the two-band ones. Default: the `framed` protocol at 115200 baud. Build with
// -DIMUREACH_LEGACY (or uncomment below) for the original device's two-band stream at 57600 baud.
// Wiring and parts: firmware/README.md. Protocols: docs/protocol.md.

// #define IMUREACH_LEGACY

#include <Wire.h>

#include "frame_encoder.h"

static const uint8_t IMU_ADDRESS[3] = {0x68, 0x69, 0x68};  // wrist, upper arm, torso (behind the multiplexer only)
static const uint8_t MULTIPLEXER = 0x70;                  // TCA9548A, A0..A2 low
#ifdef IMUREACH_LEGACY
static const uint8_t MAX_BANDS = 2;  // the original stream has no torso
#else
static const uint8_t MAX_BANDS = 3;
#endif
static const uint32_t PERIOD_US = 16667;             // 60 Hz
static const uint8_t AK8963 = 0x0C;                  // each MPU-9250's magnetometer, on its own aux bus

// MPU-9250 registers
enum : uint8_t {
  SMPLRT_DIV = 0x19, CONFIG = 0x1A, GYRO_CONFIG = 0x1B, ACCEL_CONFIG = 0x1C, ACCEL_CONFIG2 = 0x1D,
  I2C_MST_CTRL = 0x24, I2C_SLV0_ADDR = 0x25, I2C_SLV0_REG = 0x26, I2C_SLV0_CTRL = 0x27,
  ACCEL_XOUT_H = 0x3B, EXT_SENS_DATA_00 = 0x49, I2C_SLV0_DO = 0x63, USER_CTRL = 0x6A,
  PWR_MGMT_1 = 0x6B, WHO_AM_I = 0x75,
};

// full scales: +/-2000 deg/s (16.4 LSB per deg/s), +/-16 g (2048 LSB per g), AK8963 16-bit (0.15 uT per LSB)
static const float GYRO_RAD_S_PER_LSB = 3.14159265f / 180.0f / 16.4f;
static const float ACCEL_M_S2_PER_LSB = 9.80665f / 2048.0f;
static const float MAG_UT_PER_LSB = 0.15f;

static uint16_t present_blocks = 0;  // bit per 3-axis block, as in the framed protocol's mask
static float mag_ut_per_lsb[3][3];    // per band and axis: the AK8963's factory sensitivity adjustment applied
static bool multiplexed = false;      // a TCA9548A answered at start: band b is on its channel b
static bool with_torso = false;       // the torso IMU answered at start: three-band frames
static uint16_t seq = 0;
static uint32_t next_due_us = 0;

static void write_register(uint8_t device, uint8_t reg, uint8_t value) {
  Wire.beginTransmission(device);
  Wire.write(reg);
  Wire.write(value);
  Wire.endTransmission();
}

static bool read_registers(uint8_t device, uint8_t reg, uint8_t *out, uint8_t count) {
  Wire.beginTransmission(device);
  Wire.write(reg);
  if (Wire.endTransmission(false) != 0) return false;
  if (Wire.requestFrom(device, count) != count) return false;
  for (uint8_t i = 0; i < count; i++) out[i] = Wire.read();
  return true;
}

// A write to the AK8963 through the MPU-9250's I2C master (slave 0): two MPU-9250s in bypass mode
// would put both magnetometers at 0x0C on one bus.
static void write_magnetometer(uint8_t imu, uint8_t reg, uint8_t value) {
  write_register(imu, I2C_SLV0_ADDR, AK8963);
  write_register(imu, I2C_SLV0_REG, reg);
  write_register(imu, I2C_SLV0_DO, value);
  write_register(imu, I2C_SLV0_CTRL, 0x81);
  delay(10);
}

// The AK8963's factory sensitivity adjustment (fuse ROM ASAX..ASAZ): each axis reads
// H * ((ASA - 128) / 256 + 1) (AK8963 datasheet, 8.3.11). Read through slave 0 into EXT_SENS_DATA.
static void read_sensitivity(uint8_t imu, float out[3]) {
  uint8_t asa[3] = {128, 128, 128};
  write_magnetometer(imu, 0x0A, 0x00);  // CNTL1: power down before changing mode
  write_magnetometer(imu, 0x0A, 0x0F);  // fuse ROM access
  write_register(imu, I2C_SLV0_ADDR, AK8963 | 0x80);
  write_register(imu, I2C_SLV0_REG, 0x10);
  write_register(imu, I2C_SLV0_CTRL, 0x83);
  delay(10);
  read_registers(imu, EXT_SENS_DATA_00, asa, 3);
  write_magnetometer(imu, 0x0A, 0x00);
  for (uint8_t axis = 0; axis < 3; axis++) out[axis] = MAG_UT_PER_LSB * ((asa[axis] - 128) / 256.0f + 1.0f);
}

static bool start_imu(uint8_t imu, float mag_scale[3]) {
  uint8_t who = 0;
  if (!read_registers(imu, WHO_AM_I, &who, 1) || (who != 0x71 && who != 0x73)) return false;
  write_register(imu, PWR_MGMT_1, 0x80);  // reset
  delay(100);
  write_register(imu, PWR_MGMT_1, 0x01);  // best clock source
  write_register(imu, CONFIG, 0x03);      // gyro low-pass 41 Hz
  write_register(imu, SMPLRT_DIV, 0x00);
  write_register(imu, GYRO_CONFIG, 0x18);   // +/-2000 deg/s
  write_register(imu, ACCEL_CONFIG, 0x18);  // +/-16 g
  write_register(imu, ACCEL_CONFIG2, 0x03); // accel low-pass 41 Hz
  write_register(imu, USER_CTRL, 0x20);     // I2C master on
  write_register(imu, I2C_MST_CTRL, 0x0D);  // 400 kHz
  write_magnetometer(imu, 0x0B, 0x01);      // AK8963 CNTL2: reset
  read_sensitivity(imu, mag_scale);
  write_magnetometer(imu, 0x0A, 0x16);      // CNTL1: 16-bit, continuous 100 Hz
  write_register(imu, I2C_SLV0_ADDR, AK8963 | 0x80);  // then read HXL..ST2 into EXT_SENS_DATA every sample
  write_register(imu, I2C_SLV0_REG, 0x03);
  write_register(imu, I2C_SLV0_CTRL, 0x87);
  return true;
}

// Connect this band's multiplexer channel, and only it (nothing to do without a multiplexer).
static bool select_band(uint8_t band) {
  if (!multiplexed) return true;
  Wire.beginTransmission(MULTIPLEXER);
  Wire.write((uint8_t)(1 << band));
  return Wire.endTransmission() == 0;
}

static bool answers(uint8_t device) {
  Wire.beginTransmission(device);
  return Wire.endTransmission() == 0;
}

static int16_t big_endian(const uint8_t *p) { return (int16_t)((uint16_t)p[0] << 8 | p[1]); }
static int16_t little_endian(const uint8_t *p) { return (int16_t)((uint16_t)p[1] << 8 | p[0]); }

// One IMU's 9 values in IMU_CHANNELS order (gyro, accel, mag), SI units, the magnetometer turned into
// the accelerometer's axes (the AK8963's x and y are swapped and its z is reversed).
static bool read_imu(uint8_t imu, const float mag_scale[3], float out[9]) {
  uint8_t raw[14], mag[7];
  if (!read_registers(imu, ACCEL_XOUT_H, raw, 14) || !read_registers(imu, EXT_SENS_DATA_00, mag, 7)) return false;
  for (uint8_t axis = 0; axis < 3; axis++) {
    out[axis] = big_endian(raw + 8 + 2 * axis) * GYRO_RAD_S_PER_LSB;
    out[3 + axis] = big_endian(raw + 2 * axis) * ACCEL_M_S2_PER_LSB;
  }
  out[6] = little_endian(mag + 2) * mag_scale[1];
  out[7] = little_endian(mag + 0) * mag_scale[0];
  out[8] = -little_endian(mag + 4) * mag_scale[2];
  return true;
}

void setup() {
#ifdef IMUREACH_LEGACY
  Serial.begin(57600);
#else
  Serial.begin(115200);
#endif
  Wire.begin();
  Wire.setClock(400000);
  multiplexed = answers(MULTIPLEXER);
  uint8_t bands = multiplexed ? MAX_BANDS : 2;  // without a multiplexer the torso's 0x68 is the wrist's
  for (uint8_t band = 0; band < bands; band++) {
    if (select_band(band) && start_imu(IMU_ADDRESS[band], mag_ut_per_lsb[band])) {
      present_blocks |= 0x07 << (3 * band);
    }
  }
  with_torso = present_blocks & IMUREACH_TORSO_BLOCKS;
  next_due_us = micros();
}

void loop() {
  if ((int32_t)(micros() - next_due_us) < 0) return;
  next_due_us += PERIOD_US;
  uint32_t now_us = micros();
  float values[IMUREACH_N_TORSO_VALUES];  // the arm bands', then the torso's
  uint16_t blocks = present_blocks;
  for (uint8_t band = 0; band < 3; band++) {
    if ((blocks >> (3 * band) & 0x07)
        && !(select_band(band) && read_imu(IMU_ADDRESS[band], mag_ut_per_lsb[band], values + 9 * band))) {
      blocks &= ~(0x07 << (3 * band));  // a failed read: this sample says the band is absent
    }
  }
#ifdef IMUREACH_LEGACY
  // the original stream's units: deg/s, g, mG
  static const float TO_LEGACY[3] = {180.0f / 3.14159265f, 1.0f / 9.80665f, 10.0f};
  uint8_t out[IMUREACH_LEGACY_BYTES];
  for (uint8_t i = 0; i < IMUREACH_N_VALUES; i++) values[i] *= TO_LEGACY[(i % 9) / 3];
  Serial.write(out, imureach_encode_legacy(values, out));
#else
  uint8_t out[IMUREACH_TORSO_FRAME_BYTES];
  size_t length = with_torso ? imureach_encode_torso_frame(values, seq, now_us, blocks, out)
                             : imureach_encode_frame(values, seq, now_us, (uint8_t)blocks, out);
  seq++;
  Serial.write(out, length);
#endif
}

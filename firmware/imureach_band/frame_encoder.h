/* The serial frames of the imureach wearable (docs/protocol.md), in plain C99: shared by the
 * Arduino sketch and a host build that is tested against the protocol's test vectors. */
#ifndef IMUREACH_FRAME_ENCODER_H
#define IMUREACH_FRAME_ENCODER_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {  /* the sketch is C++ */
#endif

#define IMUREACH_N_VALUES 18
#define IMUREACH_ALL_BLOCKS 0x3F
#define IMUREACH_PACKET_BYTES 82  /* header 8, values 72, crc 2 */
#define IMUREACH_FRAME_BYTES 84   /* COBS adds one byte, then the 0x00 delimiter */
#define IMUREACH_LEGACY_BYTES 96  /* six blocks of marker + x, y, z as float32 */

/* Three-band frames (version 2): the torso band's 9 values after the arm bands' 18, mask bits 6-8. */
#define IMUREACH_N_TORSO_VALUES 27
#define IMUREACH_TORSO_BLOCKS 0x1C0
#define IMUREACH_ALL_TORSO_BLOCKS 0x1FF
#define IMUREACH_TORSO_PACKET_BYTES 119  /* header 9 (the mask is u16), values 108, crc 2 */
#define IMUREACH_TORSO_FRAME_BYTES 121

/* CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF): "123456789" -> 0x29B1. */
uint16_t imureach_crc16(const uint8_t *data, size_t length);

/* One framed sample: values in rad/s, m/s^2, uT, IMU_CHANNELS order; blocks absent from the
 * mask are sent as NaN. Writes IMUREACH_FRAME_BYTES into out and returns that count. */
size_t imureach_encode_frame(const float values[IMUREACH_N_VALUES], uint16_t seq, uint32_t device_time_us,
                             uint8_t blocks, uint8_t out[IMUREACH_FRAME_BYTES]);

/* One three-band sample (version 2): values in IMU_CHANNELS then TORSO_CHANNELS order, SI units;
 * blocks absent from the 9-bit mask are sent as NaN. Writes IMUREACH_TORSO_FRAME_BYTES into out. */
size_t imureach_encode_torso_frame(const float values[IMUREACH_N_TORSO_VALUES], uint16_t seq, uint32_t device_time_us,
                                   uint16_t blocks, uint8_t out[IMUREACH_TORSO_FRAME_BYTES]);

/* One sample of the original device's stream: raw values in its own units. */
size_t imureach_encode_legacy(const float raw[IMUREACH_N_VALUES], uint8_t out[IMUREACH_LEGACY_BYTES]);

#ifdef __cplusplus
}
#endif

#endif

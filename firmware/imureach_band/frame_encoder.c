#include "frame_encoder.h"

#include <string.h>

static const uint32_t QUIET_NAN_BITS = 0x7FC00000UL;
static const float LEGACY_MARKERS[6] = {1000001.0f, 1000002.0f, 1000003.0f, 2000001.0f, 2000002.0f, 2000003.0f};

uint16_t imureach_crc16(const uint8_t *data, size_t length) {
    uint16_t crc = 0xFFFF;
    for (size_t i = 0; i < length; i++) {
        crc ^= (uint16_t)data[i] << 8;
        for (int bit = 0; bit < 8; bit++) {
            crc = (crc & 0x8000) ? (uint16_t)((crc << 1) ^ 0x1021) : (uint16_t)(crc << 1);
        }
    }
    return crc;
}

static uint8_t *put_u16(uint8_t *p, uint16_t v) {
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
    return p + 2;
}

static uint8_t *put_u32(uint8_t *p, uint32_t v) {
    for (int i = 0; i < 4; i++) p[i] = (uint8_t)(v >> (8 * i));
    return p + 4;
}

static uint8_t *put_f32(uint8_t *p, float v) {
    uint32_t bits;
    memcpy(&bits, &v, sizeof bits); /* IEEE 754 single on both AVR and the host */
    return put_u32(p, bits);
}

/* COBS: no 0x00 in the output; each code byte says how far the next zero was. */
static size_t cobs_encode(const uint8_t *in, size_t length, uint8_t *out) {
    size_t code_at = 0, write = 1;
    uint8_t code = 1;
    for (size_t i = 0; i < length; i++) {
        if (in[i] == 0) {
            out[code_at] = code;
            code_at = write++;
            code = 1;
        } else {
            out[write++] = in[i];
            if (++code == 0xFF) {
                out[code_at] = code;
                code_at = write++;
                code = 1;
            }
        }
    }
    out[code_at] = code;
    return write;
}

/* version, mask (u8 or u16), seq, clock, values (NaN where the mask lacks their block), CRC; then COBS and
 * the delimiter. packet_bytes is at most IMUREACH_TORSO_PACKET_BYTES. */
static size_t encode_packet(uint8_t version, const float *values, int n_values, uint16_t blocks, uint16_t seq,
                            uint32_t device_time_us, size_t packet_bytes, uint8_t *out) {
    uint8_t packet[IMUREACH_TORSO_PACKET_BYTES];
    uint8_t *p = packet;
    *p++ = version;
    if (version == 1) {
        *p++ = (uint8_t)blocks;
    } else {
        p = put_u16(p, blocks);
    }
    p = put_u16(p, seq);
    p = put_u32(p, device_time_us);
    for (int i = 0; i < n_values; i++) {
        p = (blocks >> (i / 3) & 1) ? put_f32(p, values[i]) : put_u32(p, QUIET_NAN_BITS);
    }
    put_u16(p, imureach_crc16(packet, packet_bytes - 2));
    size_t written = cobs_encode(packet, packet_bytes, out);
    out[written++] = 0x00;
    return written;
}

size_t imureach_encode_frame(const float values[IMUREACH_N_VALUES], uint16_t seq, uint32_t device_time_us,
                             uint8_t blocks, uint8_t out[IMUREACH_FRAME_BYTES]) {
    return encode_packet(1, values, IMUREACH_N_VALUES, blocks, seq, device_time_us, IMUREACH_PACKET_BYTES, out);
}

size_t imureach_encode_torso_frame(const float values[IMUREACH_N_TORSO_VALUES], uint16_t seq, uint32_t device_time_us,
                                   uint16_t blocks, uint8_t out[IMUREACH_TORSO_FRAME_BYTES]) {
    return encode_packet(2, values, IMUREACH_N_TORSO_VALUES, blocks, seq, device_time_us,
                         IMUREACH_TORSO_PACKET_BYTES, out);
}

size_t imureach_encode_legacy(const float raw[IMUREACH_N_VALUES], uint8_t out[IMUREACH_LEGACY_BYTES]) {
    uint8_t *p = out;
    for (int block = 0; block < 6; block++) {
        p = put_f32(p, LEGACY_MARKERS[block]);
        for (int axis = 0; axis < 3; axis++) p = put_f32(p, raw[3 * block + axis]);
    }
    return IMUREACH_LEGACY_BYTES;
}

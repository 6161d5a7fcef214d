/* Host test driver: reads lines "framed SEQ TIME_US BLOCKS B0..B17", "torso SEQ TIME_US BLOCKS B0..B26"
 * (a three-band frame) or "legacy B0..B17" (values as float32 bit patterns in hex) on stdin, writes
 * each encoded frame as hex on stdout. */
#include <stdio.h>
#include <string.h>

#include "../imureach_band/frame_encoder.h"

static int read_values(float *values, int count) {
    for (int i = 0; i < count; i++) {
        unsigned long bits;
        if (scanf("%lx", &bits) != 1) return 0;
        unsigned int b = (unsigned int)bits;
        memcpy(&values[i], &b, sizeof values[i]);
    }
    return 1;
}

static void print_hex(const unsigned char *bytes, size_t length) {
    for (size_t i = 0; i < length; i++) printf("%02x", bytes[i]);
    printf("\n");
}

int main(void) {
    char kind[16];
    while (scanf("%15s", kind) == 1) {
        float values[IMUREACH_N_TORSO_VALUES];
        unsigned long seq, time_us, blocks;
        if (strcmp(kind, "framed") == 0) {
            unsigned char out[IMUREACH_FRAME_BYTES];
            if (scanf("%lu %lu %lu", &seq, &time_us, &blocks) != 3 || !read_values(values, IMUREACH_N_VALUES)) return 2;
            print_hex(out, imureach_encode_frame(values, (uint16_t)seq, (uint32_t)time_us, (uint8_t)blocks, out));
        } else if (strcmp(kind, "torso") == 0) {
            unsigned char out[IMUREACH_TORSO_FRAME_BYTES];
            if (scanf("%lu %lu %lu", &seq, &time_us, &blocks) != 3 || !read_values(values, IMUREACH_N_TORSO_VALUES)) {
                return 2;
            }
            print_hex(out, imureach_encode_torso_frame(values, (uint16_t)seq, (uint32_t)time_us, (uint16_t)blocks, out));
        } else if (strcmp(kind, "legacy") == 0) {
            unsigned char out[IMUREACH_LEGACY_BYTES];
            if (!read_values(values, IMUREACH_N_VALUES)) return 2;
            print_hex(out, imureach_encode_legacy(values, out));
        } else {
            return 2;
        }
    }
    return 0;
}

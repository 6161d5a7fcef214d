/* The band's firmware on a simulated ATmega328P (simavr), with simulated MPU-9250s on its I2C bus,
 * each with its AK8963 behind the MPU's auxiliary I2C master. WIRING says how they are wired:
 *
 *   direct        the two-band set: wrist at 0x68 and upper arm at 0x69 on the bus (the default)
 *   mux2          a TCA9548A multiplexer at 0x70, the wrist (0x68) on its channel 0, the upper arm
 *                 (0x69) on channel 1, nothing on channel 2
 *   mux3          as mux2, and the torso (0x68) on channel 2
 *   mux3-dropout  as mux3, but the torso does not answer from 0.7 s to 0.8 s of simulated time
 *
 * Every burst read that starts at ACCEL_XOUT_H is one new reading: the simulated IMU fills its
 * data registers with raw counts that follow a known pattern, and writes them to the truth file
 * (one line per reading: band (0 wrist, 1 upper arm, 2 torso), reading number, gyro x y z, accel
 * x y z, mag x y z, as the registers hold them). The firmware's UART output goes to the UART
 * file, byte for byte. The timing file, if named, gets one line per 0x00 byte the UART sends (a
 * framed sample's delimiter), in microseconds of simulated time: from the sample's first I2C start
 * to its first UART byte (reading and encoding) and to that 0x00 byte (its last), and how long of
 * it the I2C bus was busy (from each start to its stop).
 *
 *   band_simavr FIRMWARE.elf SIMULATED_SECONDS TRUTH_FILE UART_FILE [WIRING [TIMING_FILE]]
 *
 * Build: cc band_simavr.c -I/usr/include/simavr -lsimavr -o band_simavr (Debian: libsimavr-dev).
 */

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "avr_twi.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_elf.h"

enum {
  I2C_SLV0_ADDR = 0x25, I2C_SLV0_REG = 0x26, I2C_SLV0_CTRL = 0x27, ACCEL_XOUT_H = 0x3B,
  EXT_SENS_DATA_00 = 0x49, I2C_SLV0_DO = 0x63, PWR_MGMT_1 = 0x6B, WHO_AM_I = 0x75,
};
static const uint8_t AK8963_ASA[3][3] = {{0xB0, 0xA4, 0x96}, {0x71, 0x80, 0xC3}, {0x9A, 0x7C, 0xA8}};  /* per IMU */
static const uint8_t MUX_ADDRESS = 0x70;  /* TCA9548A, A0..A2 low */

typedef struct {
  uint8_t address;  /* 7-bit */
  int channel;      /* the multiplexer's channel it hangs on; -1: directly on the bus */
  uint8_t regs[128];
  uint8_t ak[32];  /* the AK8963's registers */
  int selected, index, readings, unplugged;
  uint8_t pointer;
} imu_t;

static avr_t *avr;
static avr_irq_t *bus_irq;
static imu_t imus[3];
static int n_imus = 2, has_mux = 0, mux_selected = 0;
static uint8_t mux_control = 0;  /* bit per channel, as the TCA9548A's control register */
static avr_cycle_count_t dropout_from = 0, dropout_to = 0;  /* the torso does not answer meanwhile */
static avr_cycle_count_t sample_start = 0, first_byte = 0, bus_since = 0, bus_busy = 0;  /* the timing file's */
static FILE *truth, *uart, *timing;

static void put16(uint8_t *at, int16_t value, int big_endian) {
  at[big_endian ? 0 : 1] = (uint8_t)((uint16_t)value >> 8);
  at[big_endian ? 1 : 0] = (uint8_t)value;
}

/* a new reading: raw counts in a pattern that exercises signs, magnitudes and every axis */
static void new_reading(imu_t *imu, int which) {
  int k = imu->readings++;
  int16_t gyro[3] = {(int16_t)(100 * (k % 13) - 650), (int16_t)(40 * which - 7 * k), (int16_t)(3000 - 37 * k)};
  int16_t accel[3] = {(int16_t)(20 * k - 400), (int16_t)(-1024 + which * 300), (int16_t)(2048 - 5 * k)};
  int16_t mag[3] = {(int16_t)(150 - 3 * k), (int16_t)(-200 + 11 * which + k), (int16_t)(300 - 2 * k)};
  for (int axis = 0; axis < 3; axis++) {
    put16(imu->regs + ACCEL_XOUT_H + 2 * axis, accel[axis], 1);
    put16(imu->regs + ACCEL_XOUT_H + 8 + 2 * axis, gyro[axis], 1);
    put16(imu->ak + 0x03 + 2 * axis, mag[axis], 0);  /* HXL..HZH, little-endian */
  }
  imu->ak[0x09] = 0x10;  /* ST2: 16-bit output, no overflow */
  fprintf(truth, "%d %d %d %d %d %d %d %d %d %d %d\n", which, k, gyro[0], gyro[1], gyro[2], accel[0], accel[1],
          accel[2], mag[0], mag[1], mag[2]);
}

/* the MPU's auxiliary master, slave 0: a write goes to the AK8963 at once; an enabled read copies
 * the AK8963's registers into EXT_SENS_DATA, as the MPU does every sample */
static void auxiliary_master(imu_t *imu) {
  uint8_t ctrl = imu->regs[I2C_SLV0_CTRL], reg = imu->regs[I2C_SLV0_REG];
  if (!(ctrl & 0x80) || (imu->regs[I2C_SLV0_ADDR] & 0x7F) != 0x0C) return;
  if (imu->regs[I2C_SLV0_ADDR] & 0x80) {
    for (int i = 0; i < (ctrl & 0x0F); i++) imu->regs[EXT_SENS_DATA_00 + i] = imu->ak[(reg + i) & 31];
  } else {
    imu->ak[reg & 31] = imu->regs[I2C_SLV0_DO];
    if (reg == 0x0A && (imu->regs[I2C_SLV0_DO] & 0x0F) == 0x0F) {  /* CNTL1: fuse ROM access */
      memcpy(imu->ak + 0x10, AK8963_ASA[imu - imus], 3);
    }
  }
}

static void reset(imu_t *imu) {
  memset(imu->regs, 0, sizeof(imu->regs));
  imu->regs[WHO_AM_I] = 0x71;
  imu->regs[PWR_MGMT_1] = 0x40;
  imu->ak[0x00] = 0x48;  /* WIA */
}

static void write_register(imu_t *imu, uint8_t reg, uint8_t value) {
  if (reg == PWR_MGMT_1 && (value & 0x80)) {
    reset(imu);
    return;
  }
  imu->regs[reg & 127] = value;
  if (reg == I2C_SLV0_CTRL || reg == I2C_SLV0_DO) auxiliary_master(imu);
}

static uint8_t read_register(imu_t *imu) {
  if (imu->pointer == ACCEL_XOUT_H) new_reading(imu, (int)(imu - imus));
  if (imu->pointer == EXT_SENS_DATA_00) auxiliary_master(imu);
  return imu->regs[imu->pointer++ & 127];
}

/* the TCA9548A: one control byte, written and read back; a write connects those channels */
static void multiplexer(uint8_t msg, uint8_t addr, uint8_t data) {
  if (msg & TWI_COND_STOP) mux_selected = 0;
  if (msg & TWI_COND_START) {
    mux_selected = (addr >> 1) == MUX_ADDRESS;
    if (mux_selected) avr_raise_irq(bus_irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_ACK, addr, 1));
  }
  if (!mux_selected) return;
  if (msg & TWI_COND_WRITE) {
    avr_raise_irq(bus_irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_ACK, addr, 1));
    mux_control = data;
    for (int i = 0; i < n_imus; i++) {  /* a channel selected during the dropout stays dead for that sample */
      imus[i].unplugged = imus[i].channel == 2 && avr->cycle >= dropout_from && avr->cycle < dropout_to;
    }
  }
  if (msg & TWI_COND_READ) avr_raise_irq(bus_irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_READ, addr, mux_control));
}

static int reachable(const imu_t *imu) {
  return !imu->unplugged && (imu->channel < 0 || (mux_control >> imu->channel & 1));
}

static void time_bus(uint8_t msg) {
  if ((msg & TWI_COND_START) && !bus_since) {
    bus_since = avr->cycle;
    if (!sample_start) sample_start = avr->cycle;
  }
  if ((msg & TWI_COND_STOP) && bus_since) {
    bus_busy += avr->cycle - bus_since;
    bus_since = 0;
  }
}

static void on_bus(struct avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq;
  (void)param;
  avr_twi_msg_irq_t message;
  message.u.v = value;
  uint8_t msg = message.u.twi.msg, addr = message.u.twi.addr;
  time_bus(msg);
  if (has_mux) multiplexer(msg, addr, message.u.twi.data);
  for (int i = 0; i < n_imus; i++) {
    imu_t *imu = &imus[i];
    if (msg & TWI_COND_STOP) imu->selected = 0;
    if (msg & TWI_COND_START) {
      imu->selected = (addr >> 1) == imu->address && reachable(imu);
      imu->index = 0;
      if (imu->selected) avr_raise_irq(bus_irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_ACK, addr, 1));
      if (imu->selected && (addr & 1)) imu->index = 1;  /* a read follows a register pointer set before */
    }
    if (!imu->selected) continue;
    if (msg & TWI_COND_WRITE) {
      avr_raise_irq(bus_irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_ACK, addr, 1));
      if (imu->index++ == 0) {
        imu->pointer = message.u.twi.data;
      } else {
        write_register(imu, imu->pointer++, message.u.twi.data);
      }
    }
    if (msg & TWI_COND_READ) {
      avr_raise_irq(bus_irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_READ, addr, read_register(imu)));
    }
  }
}

static double to_us(avr_cycle_count_t cycles) { return cycles * 1e6 / avr->frequency; }

static void on_uart(struct avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq;
  (void)param;
  fputc((int)(value & 0xFF), uart);
  if (!timing || !sample_start) return;
  if (!first_byte) first_byte = avr->cycle;
  if ((value & 0xFF) == 0) {
    fprintf(timing, "%.1f %.1f %.1f\n", to_us(first_byte - sample_start), to_us(avr->cycle - sample_start),
            to_us(bus_busy));
    sample_start = first_byte = bus_busy = 0;
  }
}

/* the IMUs (and the multiplexer) of a WIRING; 0 if it names none */
static int wire(const char *wiring) {
  static const struct { const char *name; int n_imus, has_mux, dropout; } WIRINGS[] = {
      {"direct", 2, 0, 0}, {"mux2", 2, 1, 0}, {"mux3", 3, 1, 0}, {"mux3-dropout", 3, 1, 1}};
  for (size_t w = 0; w < sizeof WIRINGS / sizeof WIRINGS[0]; w++) {
    if (strcmp(wiring, WIRINGS[w].name) != 0) continue;
    n_imus = WIRINGS[w].n_imus;
    has_mux = WIRINGS[w].has_mux;
    for (int i = 0; i < n_imus; i++) {
      imus[i].address = i == 1 ? 0x69 : 0x68;  /* the torso is at 0x68, as the wrist, on its own channel */
      imus[i].channel = has_mux ? i : -1;
      reset(&imus[i]);
    }
    if (WIRINGS[w].dropout) {
      dropout_from = avr->frequency * 7 / 10;
      dropout_to = avr->frequency * 8 / 10;
    }
    return 1;
  }
  return 0;
}

static const char *bus_names[2] = {[TWI_IRQ_INPUT] = "8>imus.out", [TWI_IRQ_OUTPUT] = "32<imus.in"};

int main(int argc, char **argv) {
  if (argc < 5 || argc > 7) {
    fprintf(stderr, "usage: %s FIRMWARE.elf SIMULATED_SECONDS TRUTH_FILE UART_FILE [WIRING [TIMING_FILE]]\n"
            "  WIRING: direct (default), mux2, mux3 or mux3-dropout\n", argv[0]);
    return 2;
  }
  elf_firmware_t firmware;
  memset(&firmware, 0, sizeof(firmware));
  if (elf_read_firmware(argv[1], &firmware) != 0) {
    fprintf(stderr, "%s: cannot read %s\n", argv[0], argv[1]);
    return 1;
  }
  strcpy(firmware.mmcu, "atmega328p");  /* an Arduino build carries no simavr section: the Uno's */
  firmware.frequency = 16000000;
  avr = avr_make_mcu_by_name(firmware.mmcu);
  avr_init(avr);
  avr_load_firmware(avr, &firmware);
  if (!wire(argc > 5 ? argv[5] : "direct")) {
    fprintf(stderr, "%s: unknown wiring %s (expected direct, mux2, mux3 or mux3-dropout)\n", argv[0], argv[5]);
    return 2;
  }
  truth = fopen(argv[3], "w");
  uart = fopen(argv[4], "wb");
  timing = argc > 6 ? fopen(argv[6], "w") : NULL;
  if (!truth || !uart || (argc > 6 && !timing)) {
    fprintf(stderr, "%s: cannot write %s, %s or %s\n", argv[0], argv[3], argv[4], argc > 6 ? argv[6] : "");
    return 1;
  }
  bus_irq = avr_alloc_irq(&avr->irq_pool, 0, 2, bus_names);
  avr_irq_register_notify(bus_irq + TWI_IRQ_OUTPUT, on_bus, NULL);
  avr_connect_irq(bus_irq + TWI_IRQ_INPUT, avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_INPUT));
  avr_connect_irq(avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_OUTPUT), bus_irq + TWI_IRQ_OUTPUT);

  uint32_t flags = 0;  /* the UART's bytes to us only, not echoed as text lines */
  avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
  flags &= ~AVR_UART_FLAG_STDIO;
  avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
  avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), on_uart, NULL);

  avr_cycle_count_t end = (avr_cycle_count_t)(atof(argv[2]) * firmware.frequency);
  int state = cpu_Running;
  while (avr->cycle < end && state != cpu_Done && state != cpu_Crashed) state = avr_run(avr);
  fclose(uart);
  fclose(truth);
  if (timing) fclose(timing);
  return state == cpu_Crashed ? 1 : 0;
}

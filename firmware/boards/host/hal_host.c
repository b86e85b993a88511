/*
 * hal_host.c - the firmware as a POSIX process (hal.h): the UART is a
 * pseudo-terminal (or a serial device), the time base CLOCK_MONOTONIC on
 * absolute deadlines, motors and encoders the simulated robot (sim_robot.h),
 * the battery a constant 12 V.  Usage, as `omnimpc robot-sim`:
 *
 *     omnimpc-robot-host --port pty|DEVICE [--duration S] [--watchdog-periods N]
 *                        (--key FILE | --insecure) [--tx-blocking]
 *
 * The UART transmits at the line rate (57 600 b/s, 8N1: 173.6 us a byte): the
 * firmware's frames go into a transmit ring (hal.h: never waits) drained at that
 * rate, as a TX interrupt would.  --tx-blocking instead makes hal_uart_write wait
 * until its bytes have left at the line rate, as a polled UART does (the old
 * hal_mps2.c): the tick interrupt still preempts the wait, as on silicon, so the
 * watchdog of the tick interrupt can be seen holding while the main loop is stuck
 * (make firmware-test, firmware/tools/flood.py).
 *
 * With --port pty the pty's path is the first line on stdout.  --key FILE: the
 * link key (docs/protocol.md sec. 9: 32 raw bytes, a file only its owner may
 * read or write, as omnimpc.link.keys.load_key checks); the session nonce comes
 * from /dev/urandom.
 */
#define _XOPEN_SOURCE 700

#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/select.h>
#include <sys/stat.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "omnimpc_fw/hal.h"
#include "omnimpc_fw/robot.h"
#include "sim_robot.h"

#define SUPPLY_MV 12000u
#define PWM_TOP 12000u

static int g_fd = -1;
static sim_robot g_sim;
static uint64_t g_t0_ns, g_period_us = 50000u;
static int g_started;
static uint8_t g_rx[4096];
static unsigned g_rx_head, g_rx_tail;
static unsigned long g_tx_dropped;
static volatile sig_atomic_t g_stop;
static uint8_t g_key[32];
static int g_have_key;
/* the transmitter: a ring drained at the line rate (hal.h "UART") */
static uint8_t g_tx[1024];
static unsigned g_tx_head, g_tx_tail;
static uint64_t g_tx_done_us;   /* when the last byte queued will have left [us, monotonic] */
static uint64_t g_byte_us10 = 1736; /* a byte's time [0.1 us]: 10 bits at 57 600 b/s */
static int g_tx_blocking;
/* motors, for the report at exit: robot time [us] they were last switched all off */
static uint16_t g_duty[3];
static uint64_t g_zeroed_us;
static int g_zeroed;

static uint64_t mono_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000000u + (uint64_t)ts.tv_nsec;
}

static uint64_t next_tick_us(void)
{
    return ((uint64_t)fw_app_timebase()->ticks + 1u) * g_period_us;
}

/* Hardware time [us since start]: never past the next tick until it has fired. */
static uint64_t hw_now_us(void)
{
    uint64_t t, limit;
    if (!g_started)
        return 0;
    t = (mono_ns() - g_t0_ns) / 1000u;
    limit = next_tick_us();
    return t < limit ? t : limit;
}

void hal_init(uint32_t baud)
{
    if (baud > 0u)
        g_byte_us10 = 100000000u / baud; /* 10 bits a byte (8N1), in 0.1 us */
}

static uint64_t mono_us(void) { return mono_ns() / 1000u; }

static unsigned tx_used(void) { return (g_tx_head + sizeof g_tx - g_tx_tail) % sizeof g_tx; }

/* The TX interrupt: the bytes whose time on the line has passed leave the ring. */
static void tx_service(void)
{
    uint64_t now = mono_us();
    unsigned used = tx_used(), done = used;
    uint8_t out[sizeof g_tx];
    unsigned i;
    ssize_t w;
    if (used == 0u)
        return;
    if (now < g_tx_done_us) { /* the bytes still on their way: the last ones queued */
        uint64_t left = ((g_tx_done_us - now) * 10u + g_byte_us10 - 1u) / g_byte_us10;
        done = left >= used ? 0u : used - (unsigned)left;
    }
    for (i = 0; i < done; i++) {
        out[i] = g_tx[g_tx_tail];
        g_tx_tail = (g_tx_tail + 1u) % sizeof g_tx;
    }
    if (done == 0u)
        return;
    w = write(g_fd, out, done);
    if (w < 0 || (size_t)w < done)
        g_tx_dropped++; /* nobody drains the far side: a radio loses frames too */
}

/* Microseconds until the ring is empty (0: empty now). */
static uint64_t tx_remaining_us(void)
{
    uint64_t now = mono_us();
    return tx_used() == 0u || now >= g_tx_done_us ? 0u : g_tx_done_us - now;
}

void hal_tick_start(uint32_t period_ms)
{
    g_period_us = (uint64_t)period_ms * 1000u;
    g_t0_ns = mono_ns();
    g_started = 1;
}

uint32_t hal_subtick_us(void)
{
    uint64_t now = hw_now_us(), tick = (uint64_t)fw_app_timebase()->ticks * g_period_us;
    return now > tick ? (uint32_t)(now - tick) : 0u;
}

static int read_input(void)
{
    uint8_t buf[512];
    ssize_t n = read(g_fd, buf, sizeof buf);
    ssize_t i;
    if (n <= 0)
        return 0;
    for (i = 0; i < n; i++) {
        unsigned next = (g_rx_head + 1u) % sizeof g_rx;
        if (next == g_rx_tail)
            break; /* full: a UART overrun */
        g_rx[g_rx_head] = buf[i];
        g_rx_head = next;
    }
    return 1;
}

/* The tick interrupt: the simulated hardware reaches the tick, then the firmware's. */
static void tick_interrupt(void)
{
    sim_robot_advance(&g_sim, next_tick_us());
    sim_robot_latch(&g_sim);
    fw_tick_isr();
}

void hal_idle(void)
{
    uint64_t now_us = (mono_ns() - g_t0_ns) / 1000u, deadline = next_tick_us();
    struct timeval tv;
    fd_set rd;
    tx_service();
    FD_ZERO(&rd);
    FD_SET(g_fd, &rd);
    if (now_us < deadline) {
        uint64_t wait = deadline - now_us, tx = tx_remaining_us();
        if (tx > 0u && tx < wait)
            wait = tx; /* wake when the transmitter has sent what it holds */
        tv.tv_sec = (time_t)(wait / 1000000u);
        tv.tv_usec = (suseconds_t)(wait % 1000000u);
        if (select(g_fd + 1, &rd, NULL, NULL, &tv) > 0 && read_input()) {
            tx_service();
            return; /* the firmware handles the bytes; the tick is not due yet */
        }
        tx_service();
        if ((mono_ns() - g_t0_ns) / 1000u < deadline)
            return;
    } else {
        /* late (the process was not scheduled): bytes waiting now came before the
         * tick, as a UART interrupt would have taken them in time */
        tv.tv_sec = 0;
        tv.tv_usec = 0;
        if (select(g_fd + 1, &rd, NULL, NULL, &tv) > 0 && read_input())
            return;
    }
    tick_interrupt();
}

void hal_pwm_set(unsigned ch, uint16_t duty)
{
    int was_on = g_duty[0] || g_duty[1] || g_duty[2];
    sim_robot_pwm(&g_sim, ch, duty, hw_now_us());
    if (ch < 3u)
        g_duty[ch] = duty;
    if (was_on && !(g_duty[0] || g_duty[1] || g_duty[2])) {
        g_zeroed_us = hw_now_us();
        g_zeroed = 1;
    }
}
void hal_dir_set(unsigned ch, unsigned reverse)
{
    sim_robot_dir(&g_sim, ch, reverse, hw_now_us());
}
uint16_t hal_encoder_count(unsigned ch) { return sim_robot_encoder(&g_sim, ch); }

int hal_uart_getc(uint8_t *byte)
{
    if (g_rx_tail == g_rx_head)
        return 0;
    *byte = g_rx[g_rx_tail];
    g_rx_tail = (g_rx_tail + 1u) % sizeof g_rx;
    return 1;
}

size_t hal_uart_write(const uint8_t *data, size_t n)
{
    uint64_t now = mono_us();
    size_t i;
    if (n == 0u)
        return 0;
    if (tx_used() + n >= sizeof g_tx)
        return 0; /* no room for the whole frame: dropped, never torn (hal.h) */
    for (i = 0; i < n; i++) {
        g_tx[g_tx_head] = data[i];
        g_tx_head = (g_tx_head + 1u) % sizeof g_tx;
    }
    if (g_tx_done_us < now)
        g_tx_done_us = now;
    g_tx_done_us += (n * g_byte_us10 + 9u) / 10u;
    if (g_tx_blocking) {
        /* a polled UART: wait until the bytes have left; interrupts still come (the
         * tick's, with its watchdog, and the receiver's) */
        while (tx_used() > 0u) {
            struct timespec ts = {0, 100000};
            tx_service();
            if (g_started && (mono_ns() - g_t0_ns) / 1000u >= next_tick_us())
                tick_interrupt();
            read_input();
            if (tx_used() > 0u)
                nanosleep(&ts, NULL);
        }
    }
    return n;
}

int hal_battery_mV(uint16_t *mV)
{
    *mV = SUPPLY_MV;
    return 1;
}

int hal_pose(float pose[3], float twist[3])
{
    unsigned i;
    for (i = 0; i < 3; i++) {
        pose[i] = g_sim.pose[i];
        twist[i] = g_sim.twist[i];
    }
    return 1;
}

int hal_link_key(uint8_t key[32])
{
    if (!g_have_key)
        return 0;
    memcpy(key, g_key, sizeof g_key);
    return 1;
}

/* The operating system's generator (docs/protocol.md sec. 8: the emulator uses
 * os.urandom).  A start-up without entropy must not reuse a nonce: exit. */
void hal_random(uint8_t *buf, size_t n)
{
    size_t got = 0;
    int fd = open("/dev/urandom", O_RDONLY);
    while (fd >= 0 && got < n) {
        ssize_t r = read(fd, buf + got, n - got);
        if (r <= 0)
            break;
        got += (size_t)r;
    }
    if (fd >= 0)
        close(fd);
    if (got < n) {
        fprintf(stderr, "omnimpc-robot-host: error: cannot read /dev/urandom for the session "
                "nonce\n");
        exit(3);
    }
}

/* ---- the process --------------------------------------------------------- */

/* Read the key file as omnimpc.link.keys.load_key does: a regular file (opened without
 * following a symbolic link and without waiting on a FIFO), of this user, no access for
 * group or others, in a directory group and others may not write, exactly 32 bytes;
 * else one line on stderr. */
static int load_key(const char *path)
{
    struct stat st, dir;
    uint8_t extra;
    size_t got = 0;
    char parent[4096];
    const char *slash;
    int fd = open(path, O_RDONLY | O_NOCTTY | O_NONBLOCK | O_NOFOLLOW);
    if (fd < 0) {
        fprintf(stderr, "omnimpc-robot-host: error: %s: %s\n", path,
                errno == ELOOP ? "a symbolic link; give the key file itself"
                               : strerror(errno));
        return -1;
    }
    if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
        fprintf(stderr, "omnimpc-robot-host: error: %s: not a regular file\n", path);
        close(fd);
        return -1;
    }
    if (st.st_uid != geteuid()) {
        fprintf(stderr, "omnimpc-robot-host: error: %s: owned by uid %lu, not by this user\n",
                path, (unsigned long)st.st_uid);
        close(fd);
        return -1;
    }
    if (st.st_mode & 0077) {
        fprintf(stderr, "omnimpc-robot-host: error: %s: mode %04o, group/others may access "
                "the key; chmod 600 %s\n", path, (unsigned)(st.st_mode & 07777), path);
        close(fd);
        return -1;
    }
    slash = strrchr(path, '/');
    if (slash == NULL) {
        strcpy(parent, ".");
    } else {
        size_t len = (size_t)(slash - path);
        if (len >= sizeof parent)
            len = sizeof parent - 1;
        memcpy(parent, path, len);
        parent[len == 0 ? 1 : len] = '\0';
        if (len == 0)
            parent[0] = '/';
    }
    if (stat(parent, &dir) != 0 || (dir.st_mode & 0022)) {
        fprintf(stderr, "omnimpc-robot-host: error: %s: its directory %s is writable by group "
                "or others, who could replace the key\n", path, parent);
        close(fd);
        return -1;
    }
    while (got < sizeof g_key) {
        ssize_t r = read(fd, g_key + got, sizeof g_key - got);
        if (r <= 0)
            break;
        got += (size_t)r;
    }
    if (got == sizeof g_key && read(fd, &extra, 1) == 0) {
        close(fd);
        g_have_key = 1;
        return 0;
    }
    close(fd);
    memset(g_key, 0, sizeof g_key);
    fprintf(stderr, "omnimpc-robot-host: error: %s: %s bytes, a link key has exactly 32\n",
            path, got < sizeof g_key ? "fewer than 32" : "more than 32");
    return -1;
}

static void on_signal(int sig) { g_stop = sig; }

static int make_raw(int fd)
{
    struct termios t;
    if (tcgetattr(fd, &t) != 0)
        return -1;
    t.c_iflag &= (tcflag_t) ~(IGNBRK | BRKINT | PARMRK | ISTRIP | INLCR | IGNCR | ICRNL | IXON);
    t.c_oflag &= (tcflag_t)~OPOST;
    t.c_lflag &= (tcflag_t) ~(ECHO | ECHONL | ICANON | ISIG | IEXTEN);
    t.c_cflag &= (tcflag_t) ~(CSIZE | PARENB | CSTOPB);
#ifdef CRTSCTS
    t.c_cflag &= (tcflag_t)~CRTSCTS;
#endif
    t.c_cflag |= CS8 | CREAD | CLOCAL;
    t.c_cc[VMIN] = 0;
    t.c_cc[VTIME] = 0;
    cfsetispeed(&t, B57600);
    cfsetospeed(&t, B57600);
    return tcsetattr(fd, TCSANOW, &t);
}

static void usage(void)
{
    fputs("usage: omnimpc-robot-host --port pty|DEVICE [--duration SECONDS] "
          "[--watchdog-periods N] (--key FILE | --insecure) [--tx-blocking]\n", stderr);
}

int main(int argc, char **argv)
{
    const char *port = NULL, *key_path = NULL;
    double duration = -1.0;
    long wd = 3;
    int insecure = 0;
    int i, slave = -1;
    const char *path;
    fw_config cfg;
    struct sigaction sa;
    for (i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--port") == 0 && i + 1 < argc) {
            port = argv[++i];
        } else if (strcmp(argv[i], "--duration") == 0 && i + 1 < argc) {
            duration = atof(argv[++i]);
        } else if (strcmp(argv[i], "--watchdog-periods") == 0 && i + 1 < argc) {
            wd = strtol(argv[++i], NULL, 10);
        } else if (strcmp(argv[i], "--key") == 0 && i + 1 < argc) {
            key_path = argv[++i];
        } else if (strcmp(argv[i], "--tx-blocking") == 0) {
            g_tx_blocking = 1;
        } else if (strcmp(argv[i], "--insecure") == 0) {
            insecure = 1;
        } else {
            usage();
            return 2;
        }
    }
    if (port == NULL || wd < 1 || wd > 255) {
        usage();
        return 2;
    }
    if (key_path != NULL && insecure) {
        fputs("omnimpc-robot-host: error: --key and --insecure exclude each other\n", stderr);
        return 2;
    }
    if (key_path == NULL && !insecure) {
        fputs("omnimpc-robot-host: error: no --key FILE: the link would be unauthenticated, "
              "anyone on the radio channel could drive the robot (docs/protocol.md sec. 9); "
              "give the link key, or --insecure to run without one\n", stderr);
        return 2;
    }
    if (key_path != NULL && load_key(key_path) != 0)
        return 2;
    if (strcmp(port, "pty") == 0) {
        g_fd = posix_openpt(O_RDWR | O_NOCTTY);
        if (g_fd < 0 || grantpt(g_fd) != 0 || unlockpt(g_fd) != 0 || !(path = ptsname(g_fd))) {
            fprintf(stderr, "omnimpc-robot-host: error: cannot create a pty: %s\n",
                    strerror(errno));
            return 3;
        }
        /* hold the slave open, raw, so the other program may open and close it
         * at will without hanging the master up (as omnimpc.link.transport.open_pty) */
        slave = open(path, O_RDWR | O_NOCTTY);
        if (slave < 0 || make_raw(slave) != 0) {
            fprintf(stderr, "omnimpc-robot-host: error: %s: %s\n", path, strerror(errno));
            return 3;
        }
    } else {
        path = port;
        g_fd = open(port, O_RDWR | O_NOCTTY);
        if (g_fd < 0 || make_raw(g_fd) != 0) {
            fprintf(stderr, "omnimpc-robot-host: error: cannot open %s: %s\n", port,
                    strerror(errno));
            return 3;
        }
    }
    fcntl(g_fd, F_SETFL, fcntl(g_fd, F_GETFL) | O_NONBLOCK);
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);

    fw_config_default(&cfg);
    cfg.watchdog_periods = (uint8_t)wd;
    cfg.supply_mV = SUPPLY_MV;
    cfg.pwm_top = PWM_TOP;
    cfg.battery_comp = 1;
    cfg.emulated = 1;
    cfg.allow_unkeyed = (uint8_t)insecure; /* asked for at run time (--insecure) */
    if (sim_robot_init(&g_sim, SUPPLY_MV, PWM_TOP) != 0)
        return 2;
    if (strcmp(port, "pty") == 0) {
        printf("%s\n", path); /* the one line on stdout: where to connect */
        fflush(stdout);
    }
    fprintf(stderr, "omnimpc-robot-host: on %s, period %u ms, watchdog %u ms, commands applied "
            "at arrival, transmit %s, %s\n", path, (unsigned)cfg.period_ms,
            (unsigned)(cfg.period_ms * cfg.watchdog_periods),
            g_tx_blocking ? "blocking (a polled UART)" : "ring drained at the line rate",
            g_have_key ? "signed link (key file)"
                       : "--insecure: the link is unauthenticated, anyone on the radio can drive "
                         "the robot");
    fw_app_init(&cfg);
    memset(g_key, 0, sizeof g_key); /* the firmware holds the HMAC states now */
    while (!g_stop) {
        fw_app_poll();
        if (duration >= 0.0 && (double)fw_app_timebase()->handled * cfg.period_ms * 1e-3
                                   >= duration - 1e-9)
            break;
        hal_idle();
    }
    {
        fw_robot *r = fw_app_robot();
        fprintf(stderr, "omnimpc-robot-host: stopped; {\"ticks\": %lu, \"overruns\": %lu, "
                "\"pings\": %lu, \"unexpected\": %lu, \"rx_frames\": %lu, \"rx_crc_errors\": %lu, "
                "\"rx_framing_errors\": %lu, \"rx_lost\": %lu, \"rx_bad_signature\": %lu, "
                "\"rx_stale\": %lu, \"rx_unsigned\": %lu, \"tx_overflow\": %lu, \"late\": %lu, "
                "\"pings_dropped\": %lu, \"tx_dropped\": %lu, \"wd_isr_trips\": %lu, "
                "\"motors_zeroed_ms\": %.3f}\n",
                (unsigned long)fw_app_timebase()->handled,
                (unsigned long)fw_app_timebase()->overruns, (unsigned long)r->pings,
                (unsigned long)r->unexpected, (unsigned long)r->dec.count.frames,
                (unsigned long)r->dec.count.crc_errors,
                (unsigned long)r->dec.count.framing_errors,
                (unsigned long)r->dec.count.seq_lost, (unsigned long)r->dec.count.bad_signature,
                (unsigned long)r->dec.count.stale,
                (unsigned long)r->dec.count.unsigned_rejected, g_tx_dropped,
                (unsigned long)r->late, (unsigned long)r->pings_dropped,
                (unsigned long)r->tx_dropped, (unsigned long)r->wd_isr_trips,
                g_zeroed ? (double)g_zeroed_us / 1000.0 : -1.0);
        for (i = 0; i < 3; i++)
            hal_pwm_set((unsigned)i, 0);
    }
    close(g_fd);
    if (slave >= 0)
        close(slave);
    return g_stop ? 128 + (int)g_stop : 0;
}

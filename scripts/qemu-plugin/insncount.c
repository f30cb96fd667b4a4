/*
 * insncount: a QEMU TCG plugin (plugin API version 1, QEMU 7.2's) that counts the guest
 * instructions a qemu-user run executes, and apart from them those executed between a
 * call of an "enter" address and the matching call of a "leave" address (nesting
 * allowed) -- harrier's device model marks its own work with harrier_model_enter and
 * harrier_model_leave (driver/src/model.rs, module `cost`), so the host's share of a
 * frame can be counted without the model's.
 *
 *   qemu-arm -plugin ./libinsncount.so,enter=0x...,leave=0x...,out=counts.txt[,hist=h.txt] prog
 *
 * Counting is per translation block, at the block's start (its whole instruction count):
 * exact for blocks that run to their end, which is every block but one cut by a signal
 * or an exception (none in the programs measured here). One vCPU is assumed (the
 * counters are not per thread): run single-threaded programs.
 *
 * The declarations below are this file's own: the few functions, types and constants of
 * QEMU's documented plugin ABI (docs/devel/tcg-plugins.rst, include/qemu/qemu-plugin.h,
 * QEMU_PLUGIN_VERSION 1 in QEMU 7.2) that it uses, written for it, so that it builds
 * without QEMU's sources. The symbols resolve against the qemu-arm binary at load time.
 *
 * Copyright the harrier authors. Licence: MIT OR Apache-2.0 (the repository's).
 */
#include <inttypes.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* --- the plugin ABI this file uses (QEMU_PLUGIN_VERSION 1) --- */
typedef uint64_t qemu_plugin_id_t;
struct qemu_plugin_tb;
typedef struct qemu_info_t qemu_info_t; /* opaque here: not read */
enum qemu_plugin_cb_flags { QEMU_PLUGIN_CB_NO_REGS, QEMU_PLUGIN_CB_R_REGS, QEMU_PLUGIN_CB_RW_REGS };
typedef void (*qemu_plugin_udata_cb_t)(qemu_plugin_id_t id, void *userdata);
typedef void (*qemu_plugin_vcpu_udata_cb_t)(unsigned int vcpu_index, void *userdata);
typedef void (*qemu_plugin_vcpu_tb_trans_cb_t)(qemu_plugin_id_t id, struct qemu_plugin_tb *tb);
extern void qemu_plugin_register_vcpu_tb_trans_cb(qemu_plugin_id_t id,
                                                  qemu_plugin_vcpu_tb_trans_cb_t cb);
extern void qemu_plugin_register_vcpu_tb_exec_cb(struct qemu_plugin_tb *tb,
                                                 qemu_plugin_vcpu_udata_cb_t cb,
                                                 enum qemu_plugin_cb_flags flags, void *userdata);
extern size_t qemu_plugin_tb_n_insns(const struct qemu_plugin_tb *tb);
extern uint64_t qemu_plugin_tb_vaddr(const struct qemu_plugin_tb *tb);
extern void qemu_plugin_register_atexit_cb(qemu_plugin_id_t id, qemu_plugin_udata_cb_t cb,
                                           void *userdata);
#define EXPORT __attribute__((visibility("default")))
EXPORT int qemu_plugin_version = 1;
EXPORT int qemu_plugin_install(qemu_plugin_id_t id, const qemu_info_t *info, int argc,
                               char **argv);
/* --- end of the ABI --- */

static uint64_t enter_addr, leave_addr;
static const char *out_path, *hist_path;

/* hist=PATH: instructions outside the marked ranges per block start address (for
 * finding where the host's share goes; map the addresses with nm). */
#define HIST_SLOTS (1u << 16)
static uint64_t hist_addr[HIST_SLOTS], hist_count[HIST_SLOTS];

static void hist_add(uint64_t va, uint64_t n)
{
    uint32_t h = (uint32_t)((va >> 1) * 2654435761u) & (HIST_SLOTS - 1);
    for (uint32_t k = 0; k < HIST_SLOTS; k++, h = (h + 1) & (HIST_SLOTS - 1)) {
        if (hist_addr[h] == va || hist_count[h] == 0) {
            hist_addr[h] = va;
            hist_count[h] += n;
            return;
        }
    }
}
static uint64_t total, inside, entries;
static int64_t depth;

/* userdata: a block's record: its instruction count, with bit 62 for "starts at enter"
 * and bit 61 for "starts at leave", and its address (for hist=). */
struct block {
    uint64_t u, va;
};
#define AT_ENTER (1ULL << 62)
#define AT_LEAVE (1ULL << 61)

static void on_exec(unsigned int vcpu, void *udata)
{
    const struct block *b = udata;
    uint64_t u = b->u;
    uint64_t n = u & (AT_LEAVE - 1);
    (void)vcpu;
    total += n;
    if (u & AT_LEAVE) {
        if (depth > 0)
            depth--;
    }
    if (depth > 0)
        inside += n;
    else if (hist_path && !(u & AT_ENTER))
        hist_add(b->va, n);
    if (u & AT_ENTER) {
        depth++;
        entries++;
        inside += n; /* the marker itself is the model's */
    }
}

static void on_translate(qemu_plugin_id_t id, struct qemu_plugin_tb *tb)
{
    uint64_t va = qemu_plugin_tb_vaddr(tb);
    uint64_t u = qemu_plugin_tb_n_insns(tb);
    (void)id;
    if (enter_addr && va == enter_addr)
        u |= AT_ENTER;
    if (leave_addr && va == leave_addr)
        u |= AT_LEAVE;
    /* One record per translation, kept for the run (blocks are retranslated rarely). */
    struct block *b = malloc(sizeof *b);
    if (!b) {
        perror("insncount");
        abort();
    }
    b->u = u;
    b->va = va;
    qemu_plugin_register_vcpu_tb_exec_cb(tb, on_exec, QEMU_PLUGIN_CB_NO_REGS, b);
}

static void at_exit(qemu_plugin_id_t id, void *p)
{
    FILE *f = out_path ? fopen(out_path, "w") : stderr;
    (void)id;
    (void)p;
    if (!f) {
        perror(out_path);
        f = stderr;
    }
    fprintf(f, "total %" PRIu64 "\ninside %" PRIu64 "\noutside %" PRIu64 "\nentries %" PRIu64 "\n",
            total, inside, total - inside, entries);
    if (f != stderr)
        fclose(f);
    if (hist_path) {
        FILE *h = fopen(hist_path, "w");
        if (!h) {
            perror(hist_path);
            return;
        }
        for (uint32_t k = 0; k < HIST_SLOTS; k++)
            if (hist_count[k])
                fprintf(h, "0x%" PRIx64 " %" PRIu64 "\n", hist_addr[k], hist_count[k]);
        fclose(h);
    }
}

EXPORT int qemu_plugin_install(qemu_plugin_id_t id, const qemu_info_t *info, int argc,
                               char **argv)
{
    (void)info;
    for (int i = 0; i < argc; i++) {
        const char *a = argv[i];
        if (!strncmp(a, "enter=", 6))
            enter_addr = strtoull(a + 6, NULL, 0);
        else if (!strncmp(a, "leave=", 6))
            leave_addr = strtoull(a + 6, NULL, 0);
        else if (!strncmp(a, "out=", 4))
            out_path = a + 4;
        else if (!strncmp(a, "hist=", 5))
            hist_path = a + 5;
        else {
            fprintf(stderr, "insncount: unknown argument %s (enter=, leave=, out=, hist=)\n", a);
            return 1;
        }
    }
    if (!enter_addr != !leave_addr) {
        fprintf(stderr, "insncount: give both enter= and leave=, or neither\n");
        return 1;
    }
    qemu_plugin_register_vcpu_tb_trans_cb(id, on_translate);
    qemu_plugin_register_atexit_cb(id, at_exit, NULL);
    return 0;
}

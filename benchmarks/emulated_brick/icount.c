/*
 * icount: a qemu TCG plugin (qemu-user, API version 1 as in qemu 7.2) that counts
 * the guest instructions executed and logs every system call with the count at
 * that moment, so that a host script can cut a run into segments (ticks, parts of
 * a tick) at syscalls the guest makes: its sysfs reads and writes, its log writes,
 * the lock-step clock's pipe, and marker lseek()s on /dev/null whose offset is a
 * code (benchmarks/emulated_brick/guest.py).
 *
 *   qemu-arm -plugin libicount.so,out=FILE -cpu arm926 ...
 *
 * FILE gets one line per syscall, "S <count> <number> <a1> <a2> <a3> <blocks> <mem>",
 * and "E <count> <blocks> <mem>" when the guest exits. The count goes up by a
 * translation block's instruction count each time the block starts (an inline
 * add: no callback per block); <blocks> counts the blocks executed (a block ends
 * at each branch, taken or not, so instructions / blocks is the instructions per
 * branch), <mem> the loads and stores (one per memory access of an instruction;
 * an LDM/STM of n registers counts n). A block ends at every branch and at every svc, so at a syscall the
 * count is exact; ARM instructions skipped by their condition code are counted,
 * as they take an issue slot on the ARM926 too. One guest thread is assumed (the
 * add is not atomic); ev3bike's runtime has one.
 */
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <qemu-plugin.h>

QEMU_PLUGIN_EXPORT int qemu_plugin_version = QEMU_PLUGIN_VERSION;

static uint64_t insns, blocks, mems;
static FILE *out;

static void tb_trans(qemu_plugin_id_t id, struct qemu_plugin_tb *tb)
{
    size_t i, n = qemu_plugin_tb_n_insns(tb);

    qemu_plugin_register_vcpu_tb_exec_inline(tb, QEMU_PLUGIN_INLINE_ADD_U64, &insns, n);
    qemu_plugin_register_vcpu_tb_exec_inline(tb, QEMU_PLUGIN_INLINE_ADD_U64, &blocks, 1);
    for (i = 0; i < n; i++) {
        qemu_plugin_register_vcpu_mem_inline(qemu_plugin_tb_get_insn(tb, i), QEMU_PLUGIN_MEM_RW,
                                             QEMU_PLUGIN_INLINE_ADD_U64, &mems, 1);
    }
}

static void on_syscall(qemu_plugin_id_t id, unsigned int vcpu, int64_t num,
                       uint64_t a1, uint64_t a2, uint64_t a3, uint64_t a4,
                       uint64_t a5, uint64_t a6, uint64_t a7, uint64_t a8)
{
    /* Arguments are 32-bit registers on ARM: print them as signed ints. */
    fprintf(out, "S %" PRIu64 " %" PRId64 " %d %d %d %" PRIu64 " %" PRIu64 "\n", insns, num,
            (int32_t)a1, (int32_t)a2, (int32_t)a3, blocks, mems);
    /* exit_group / exit: the atexit callback may not run after them in every qemu. */
    if (num == 248 || num == 1) {
        fprintf(out, "E %" PRIu64 " %" PRIu64 " %" PRIu64 "\n", insns, blocks, mems);
        fflush(out);
    }
}

static void at_exit(qemu_plugin_id_t id, void *p)
{
    fprintf(out, "E %" PRIu64 " %" PRIu64 " %" PRIu64 "\n", insns, blocks, mems);
    fclose(out);
    out = NULL;
}

QEMU_PLUGIN_EXPORT int qemu_plugin_install(qemu_plugin_id_t id, const qemu_info_t *info,
                                           int argc, char **argv)
{
    const char *path = NULL;
    int i;

    for (i = 0; i < argc; i++) {
        if (strncmp(argv[i], "out=", 4) == 0) {
            path = argv[i] + 4;
        } else {
            fprintf(stderr, "icount: unknown argument %s (only out=FILE)\n", argv[i]);
            return 1;
        }
    }
    if (path == NULL) {
        fprintf(stderr, "icount: out=FILE is required\n");
        return 1;
    }
    out = fopen(path, "w");
    if (out == NULL) {
        perror(path);
        return 1;
    }
    /* A large buffer: a line per syscall must not cost a write per line. */
    setvbuf(out, NULL, _IOFBF, 1 << 20);
    qemu_plugin_register_vcpu_tb_trans_cb(id, tb_trans);
    qemu_plugin_register_vcpu_syscall_cb(id, on_syscall);
    qemu_plugin_register_atexit_cb(id, at_exit, NULL);
    return 0;
}

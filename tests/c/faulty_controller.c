/*
 * A controller library with one mistake, for the tests of what mrv-agent and the world do with
 * it (tests/controllers.rs). It drives MRV i straight ahead at a constant rate, and MRV
 * $MRV_FAULT_MRV makes the mistake named by $MRV_FAULT = KIND@K from tick K:
 *
 *     segv@K      dereferences NULL on tick K (SIGSEGV: the process dies)
 *     nan@K       track_rates[0] = NaN on tick K only
 *     mode@K      mode = 9 on tick K only
 *     long@K      a message of 10 bytes on tick K only (the runs allow fewer)
 *     error@K     the step returns 7 on tick K only
 *     hang@K      the step never returns from tick K on
 *     refuse      mrv_controller_new refuses the run
 *     loop-new    mrv_controller_new never returns
 *     fork-new    mrv_controller_new forks a child that sleeps for a minute
 *     fork@K      the step forks such a child on tick K
 *     declare     mrv_controller_declare declares a value named `Hops` (the rules refuse it)
 *
 * and in every process that loads it, whatever the MRV, $MRV_LOAD_FAULT names a mistake of its
 * load (a constructor run by dlopen, so `mrv-agent --check` makes it too):
 *
 *     loop        the load never returns
 *     fork        the load forks a child that sleeps for a minute
 *     spew        the load prints 8 MB to stdout and to stderr without a newline
 *
 * Built with -DFAULTY_ABI=N it says it was built against controller ABI N.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "mrv_controller.h"

#ifdef FAULTY_ABI
MRV_EXPORT uint32_t mrv_controller_abi_version(void) { return FAULTY_ABI; }
MRV_EXPORT uint32_t mrv_controller_protocol_version(void) { return MRV_PROTOCOL_VERSION; }
#else
MRV_CONTROLLER_ABI()
#endif

static void sleeper(void) {
    if (fork() == 0) {
        sleep(60);
        _exit(0);
    }
}

__attribute__((constructor)) static void on_load(void) {
    const char* fault = getenv("MRV_LOAD_FAULT");
    if (!fault) return;
    if (strcmp(fault, "loop") == 0)
        for (;;) {
        }
    if (strcmp(fault, "fork") == 0) sleeper();
    if (strcmp(fault, "spew") == 0) {
        static char block[65536];
        memset(block, 'x', sizeof block);
        for (int i = 0; i < 128; i++) {
            fwrite(block, 1, sizeof block, stdout);
            fwrite(block, 1, sizeof block, stderr);
        }
        fflush(stdout);
    }
}

struct faulty {
    int mine;
    char kind[16];
    unsigned long long at;
};

void* mrv_controller_new(const struct mrv_controller_spec* spec, char* why, size_t why_len) {
    struct faulty* f = calloc(1, sizeof *f);
    const char* fault = getenv("MRV_FAULT");
    const char* who = getenv("MRV_FAULT_MRV");
    f->mine = fault && who && (uint32_t)atoi(who) == spec->id;
    if (f->mine) {
        const char* at = strchr(fault, '@');
        size_t n = at ? (size_t)(at - fault) : strlen(fault);
        memcpy(f->kind, fault, n < sizeof f->kind - 1 ? n : sizeof f->kind - 1);
        f->at = at ? strtoull(at + 1, NULL, 10) : 0;
        if (strcmp(f->kind, "refuse") == 0) {
            snprintf(why, why_len, "this controller refuses MRV %u (MRV_FAULT=refuse)", spec->id);
            free(f);
            return NULL;
        }
        if (strcmp(f->kind, "loop-new") == 0)
            for (;;) {
            }
        if (strcmp(f->kind, "fork-new") == 0) sleeper();
    }
    return f;
}

int32_t mrv_controller_step(void* controller, const struct mrv_sensor_sample* s, const struct mrv_inbox* inbox,
                            struct mrv_reply* r) {
    (void)inbox;
    const struct faulty* f = controller;
    r->track_rates[0] = r->track_rates[1] = 0.5;
    r->mode = MRV_MODE_BLIND;
    if (!f->mine || s->header.tick < f->at) return 0;
    int now = s->header.tick == f->at;
    if (now && strcmp(f->kind, "segv") == 0) {
        volatile int* nothing = NULL;
        *nothing = 1;
    }
    if (now && strcmp(f->kind, "nan") == 0) r->track_rates[0] = NAN;
    if (now && strcmp(f->kind, "mode") == 0) r->mode = 9;
    if (now && strcmp(f->kind, "long") == 0) {
        memset(r->message, 'x', 10);
        r->message_len = 10;
    }
    if (now && strcmp(f->kind, "error") == 0) return 7;
    if (now && strcmp(f->kind, "fork") == 0) sleeper();
    if (strcmp(f->kind, "hang") == 0)
        for (;;) {
        }
    return 0;
}

void mrv_controller_free(void* controller) { free(controller); }

MRV_EXPORT int32_t mrv_controller_declare(void* controller, struct mrv_declaration* d) {
    const struct faulty* f = controller;
    if (f->mine && strcmp(f->kind, "declare") == 0) mrv_declare_value(d, "Hops", "");
    return 0;
}

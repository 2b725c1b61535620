/* Importer-side helper: one communication step of many co-simulation FMU instances in one call.
 *
 * The orchestrator exchanges values with eight cell FMUs every 0.2 ms. Through ctypes each
 * exchange costs three Python-to-C calls (about 4 us); this loop makes them from C, with the
 * function pointers fmpy has already loaded. It knows nothing of the models: it sets the inputs,
 * steps and reads the outputs of each slot, and stops at the first call that fails, saying which
 * slot, which call and which status, so that Python can raise the usual FmuError. Warnings
 * (status 1) count as success, as in CellFmu.exchange. */
#include <stdbool.h>
#include <stddef.h>

typedef int (*set2_fn)(void *, const unsigned int *, size_t, const double *);
typedef int (*step2_fn)(void *, double, double, int);
typedef int (*get2_fn)(void *, const unsigned int *, size_t, double *);
typedef int (*set3_fn)(void *, const unsigned int *, size_t, const double *, size_t);
typedef int (*step3_fn)(void *, double, double, bool, bool *, bool *, bool *, double *);
typedef int (*get3_fn)(void *, const unsigned int *, size_t, double *, size_t);

typedef struct {
    int fmi_version; /* 2 or 3 */
    void *component;
    void *set_real;  /* fmi2SetReal or fmi3SetFloat64 */
    void *do_step;   /* fmi2DoStep or fmi3DoStep */
    void *get_real;  /* fmi2GetReal or fmi3GetFloat64 */
    const unsigned int *vr_in;
    size_t n_in;
    const unsigned int *vr_out;
    size_t n_out;
} ExchangeSlot;

enum { PHASE_SET = 0, PHASE_STEP = 1, PHASE_GET = 2 };

/* Returns -1 when every slot succeeded, else 3 * slot + phase of the first failure, with the
 * FMI status in *status. inputs and outputs are row-major, one row of in_stride (out_stride)
 * values per slot. */
int batch_exchange(const ExchangeSlot *slots, int n_slots, double t, double h, const double *inputs,
                   int in_stride, double *outputs, int out_stride, int *status)
{
    int k, s;
    bool flag;
    double last_time;
    for (k = 0; k < n_slots; k++) {
        const ExchangeSlot *x = &slots[k];
        const double *in = inputs + (size_t)k * in_stride;
        double *out = outputs + (size_t)k * out_stride;
        if (x->fmi_version == 2) {
            s = ((set2_fn)x->set_real)(x->component, x->vr_in, x->n_in, in);
            if (s > 1) goto fail_set;
            s = ((step2_fn)x->do_step)(x->component, t, h, 1);
            if (s > 1) goto fail_step;
            s = ((get2_fn)x->get_real)(x->component, x->vr_out, x->n_out, out);
            if (s > 1) goto fail_get;
        } else {
            s = ((set3_fn)x->set_real)(x->component, x->vr_in, x->n_in, in, x->n_in);
            if (s > 1) goto fail_set;
            s = ((step3_fn)x->do_step)(x->component, t, h, true, &flag, &flag, &flag, &last_time);
            if (s > 1) goto fail_step;
            s = ((get3_fn)x->get_real)(x->component, x->vr_out, x->n_out, out, x->n_out);
            if (s > 1) goto fail_get;
        }
    }
    return -1;
fail_set:
    *status = s;
    return 3 * k + PHASE_SET;
fail_step:
    *status = s;
    return 3 * k + PHASE_STEP;
fail_get:
    *status = s;
    return 3 * k + PHASE_GET;
}

/* A closed loop in C against the generated `asv` solver (generated/asv_capi).
 *
 * The vessel is the controller's own model, stepped by asv_model_step with the
 * weights and window of the step just taken, so the example needs nothing but
 * the library. The reference
 * is a straight line at 0.3 m/s along the x axis; the vessel starts 0.5 m to
 * the side, turned 0.3 rad. Each step prints the time and the four thruster
 * commands with 17 digits, so a test can compare them with the Rust path.
 *
 * Build and run (from the workspace root):
 *   cargo build --release -p asv_capi
 *   cc examples/c/closed_loop.c -I generated/asv_capi/include -L target/release \
 *      -lasv_capi -Wl,-rpath,$PWD/target/release -lm -o closed_loop
 *   ./closed_loop weights/paper.safetensors 100
 */
#include <stdio.h>
#include <stdlib.h>

#include "asv.h"

static void fail(const char *what, asv_solver *s, int status) {
    fprintf(stderr, "%s failed (%d, %s): %s\n", what, status, asv_status_name(status), asv_last_error(s));
    exit(1);
}

int main(int argc, char **argv) {
    const char *weights = argc > 1 ? argv[1] : NULL;
    int steps = argc > 2 ? atoi(argv[2]) : 100;
    if (asv_abi_version() != ASV_ABI_VERSION) {
        fprintf(stderr, "library ABI %u, header %d\n", asv_abi_version(), ASV_ABI_VERSION);
        return 1;
    }
    asv_solver *mpc = asv_new(ASV_QP_SPEC);
    if (!mpc) {
        fprintf(stderr, "asv_new failed\n");
        return 1;
    }
    int status;
    if (weights) {
        if ((status = asv_load_weights(mpc, weights)) < 0) fail("asv_load_weights", mpc, status);
    }

    double x[ASV_NX] = {0.0, 0.5, 0.3, 0.0, 0.0, 0.0};
    double x_ref[(ASV_N + 1) * ASV_NX] = {0};
    double u_ref[ASV_N * ASV_NU] = {0};
    double u[ASV_NU], x_next[ASV_NX];
    const double speed = 0.3;
    if ((status = asv_initialize(mpc, x)) < 0) fail("asv_initialize", mpc, status);

    for (int k = 0; k < steps; k++) {
        double t = k * ASV_DT;
        for (int i = 0; i <= ASV_N; i++) {
            double *r = &x_ref[i * ASV_NX];
            r[0] = speed * (t + i * ASV_DT);
            r[1] = r[2] = r[4] = r[5] = 0.0;
            r[3] = speed;
        }
        status = asv_step(mpc, x_ref, u_ref, x, u);
        if (status < 0) fail("asv_step", mpc, status);
        printf("%.3f,%.17g,%.17g,%.17g,%.17g,%d\n", t, u[0], u[1], u[2], u[3], status);
        /* The vessel moves: the model's step with the window this step used. */
        if ((status = asv_model_step(mpc, x, u, x_next)) < 0) fail("asv_model_step", mpc, status);
        if ((status = asv_applied(mpc, x, u)) < 0) fail("asv_applied", mpc, status);
        for (int i = 0; i < ASV_NX; i++) x[i] = x_next[i];
    }
    uint64_t taken, fallbacks, refused_refs, refused_states, restarts;
    asv_event_counters(mpc, &taken, &fallbacks, &refused_refs, &refused_states, &restarts);
    fprintf(stderr, "%llu steps, %llu fallbacks, %llu refused references, %llu refused states, %llu restarts, "
            "final position (%.3f, %.3f) m\n", (unsigned long long)taken, (unsigned long long)fallbacks,
            (unsigned long long)refused_refs, (unsigned long long)refused_states, (unsigned long long)restarts, x[0],
            x[1]);
    asv_free(mpc);
    return 0;
}

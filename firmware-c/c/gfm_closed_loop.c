/* gfm_closed_loop.c: the C interface in a closed loop, as a C application
 * would use it.
 *
 * A stiff grid behind the filter L_f, R_f (values from the parameter set),
 * driven by the averaged converter voltage (d - mean d) V_dc applied one
 * tick late, integrated by forward Euler. Every call and every tick is
 * printed as one line with the floats as raw IEEE bits, so that a Rust test
 * (firmware-c/tests/c_program.rs) can replay the same calls and
 * measurements through Controller::<f32>::tick and compare bit for bit:
 *
 *   L <sizeof GfmController> <sizeof GfmParams> <sizeof GfmOutput> <abi version>
 *   P <the GfmParams used, as 32-bit words>
 *   C <tick> <call> <arg1 bits> <arg2 bits> <result>   a call (before that tick)
 *   E <tick> <result> <param> <message>                a refused call's error
 *   T <tick> <i_a i_b i_c v_a v_b v_c v_dc bits> <d_a d_b d_c bits>
 *     <gates> <e_d bits> <e_q bits> <status> <fault> <cur lim> <volt lim>
 *     <supervisor state> <its fault> <restarts used> <window ticks left>
 *     <P_r bits> <Q_r bits>   (the last two: the references in force)
 *
 * The schedule: start() with the built-in PLL on a grid at an unknown
 * angle, the ramp to the references, a refused reference, f_ff changes,
 * an overcurrent spike on one current sample (a trip, the wait, the
 * re-synchronisation and the ramp of the automatic restart), a grid phase
 * jump, a sag (current limiting), a non-finite sample (latched), reset()
 * and a restart with set_angle() + enable().
 *   X <ticks>                                           end
 *
 * Usage: gfm_closed_loop [table-i | table-ii-5kw | user] [ticks]
 * Exit status 0, or 1 when a call that must succeed did not. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "gfm.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

static uint32_t bits(float x) {
    uint32_t u;
    memcpy(&u, &x, sizeof u);
    return u;
}

static GfmController controller; /* zero-initialised static storage */
static int failures;

static void call(long n, const char *name, float a, float b, GfmResult r, const GfmParamError *e) {
    printf("C %ld %s %08lx %08lx %ld\n", n, name, (unsigned long)bits(a), (unsigned long)bits(b),
           (long)r);
    if (r == GFM_RESULT_ERR_INVALID_PARAM && e != NULL) {
        printf("E %ld %ld %s %s\n", n, (long)r, e->param, e->message);
    }
}

/* A call that must succeed. */
static void must(long n, const char *name, float a, float b, GfmResult r, const GfmParamError *e) {
    call(n, name, a, b, r, e);
    if (r != GFM_RESULT_OK) {
        fprintf(stderr, "tick %ld: %s returned %ld\n", n, name, (long)r);
        failures++;
    }
}

int main(int argc, char **argv) {
    const char *set = argc > 1 ? argv[1] : "table-ii-5kw";
    long ticks = argc > 2 ? strtol(argv[2], NULL, 10) : 20000;
    GfmParams p;
    GfmParamError err;
    if (strcmp(set, "table-i") == 0) {
        p = gfm_params_table_i();
    } else if (strcmp(set, "table-ii-5kw") == 0) {
        p = gfm_params_table_ii_5kw();
        /* 20 000 ticks are 0.4 s at 50 kHz: a shorter wait, so that the
         * automatic restart fits in the run. */
        p.t_restart_s = 0.02f;
    } else if (strcmp(set, "user") == 0) {
        /* A user's converter: 10 kW, 400 V, 20 kHz, conventional VA,
         * delay compensation on. */
        p = gfm_params_table_ii_5kw();
        p.s_base_va = 10e3f;
        p.v_base_ll_rms_v = 400.0f;
        p.f_s_hz = 20e3f;
        p.l_f_pu = 0.08f;
        p.r_f_pu = 0.01f;
        p.f_ireg_hz = 1500.0f;
        p.f_ff_hz = 300.0f;
        p.f_pqreg_hz = 2.0f;
        p.va_design = GFM_VA_DESIGN_CONVENTIONAL;
        p.delay_compensation = 1;
        /* Its own supervisor settings. */
        p.ramp_pu_per_s = 5.0f;
        p.f_pll_hz = 30.0f;
        p.t_restart_s = 0.05f;
        p.restart_max = 2;
        p.restart_window_s = 10.0f;
    } else {
        fprintf(stderr, "unknown parameter set %s\n", set);
        return 2;
    }
    printf("L %lu %lu %lu %lu\n", (unsigned long)sizeof(GfmController),
           (unsigned long)sizeof(GfmParams), (unsigned long)sizeof(GfmOutput),
           (unsigned long)gfm_abi_version());

    {
        uint32_t w[sizeof p / 4];
        memcpy(w, &p, sizeof w);
        printf("P");
        for (size_t k = 0; k < sizeof w / 4; k++) printf(" %08lx", (unsigned long)w[k]);
        printf("\n");
    }

    /* Calls before init are refused on zeroed storage. */
    call(-1, "enable_uninitialised", 0.0f, 0.0f, gfm_enable(&controller), NULL);
    must(-1, "validate", 0.0f, 0.0f, gfm_params_validate(&p, &err), &err);
    must(-1, "init", 0.0f, 0.0f, gfm_controller_init(&controller, &p, &err), &err);

    /* The plant, in SI. */
    const float v_ll = p.v_base_ll_rms_v, s = p.s_base_va;
    const float z_base = v_ll * v_ll / s;
    const float omega_g = 2.0f * (float)M_PI * p.f_base_hz;
    const float l_f = p.l_f_pu * z_base / omega_g, r_f = p.r_f_pu * z_base;
    const float ts = 1.0f / p.f_s_hz;
    const float v_peak = v_ll * 0.81649658f;
    const float v_dc = 2.0f * v_peak;
    const float i_peak = s / (1.5f * v_peak);
    float theta_g = 0.3f, grid_amp = v_peak;
    float i[3] = {0.0f, 0.0f, 0.0f};
    float e_applied[3] = {0.0f, 0.0f, 0.0f};
    const float nyquist = 0.5f * p.f_s_hz;

    for (long n = 0; n < ticks; n++) {
        /* The command schedule (the main loop's calls in an application). */
        if (n == 0) {
            must(n, "set_power_references", 0.3f, 0.1f,
                 gfm_set_power_references(&controller, 0.3f, 0.1f, &err), &err);
            must(n, "start", 0.0f, 0.0f, gfm_start(&controller), NULL);
        } else if (n == ticks / 10) {
            must(n, "set_power_references", 0.5f, 0.1f,
                 gfm_set_power_references(&controller, 0.5f, 0.1f, &err), &err);
        } else if (n == ticks / 5) {
            call(n, "set_power_references", 2.5f, 0.0f,
                 gfm_set_power_references(&controller, 2.5f, 0.0f, &err), &err);
        } else if (n == 2 * ticks / 5) {
            must(n, "set_feedforward", 0.6f * nyquist, 0.0f,
                 gfm_set_feedforward(&controller, 0.6f * nyquist, &err), &err);
            call(n, "set_feedforward", nyquist, 0.0f, gfm_set_feedforward(&controller, nyquist, &err),
                 &err);
        } else if (n == 11 * ticks / 20) {
            theta_g += 0.3f; /* grid phase jump */
        } else if (n == 13 * ticks / 20) {
            grid_amp = 0.5f * v_peak; /* sag: current limiting */
        } else if (n == 7 * ticks / 10) {
            grid_amp = v_peak;
        } else if (n == 3 * ticks / 4 + 100) {
            must(n, "reset", 0.0f, 0.0f, gfm_reset(&controller), NULL);
            must(n, "set_angle", theta_g, 0.0f, gfm_set_angle(&controller, theta_g), NULL);
            must(n, "enable", 0.0f, 0.0f, gfm_enable(&controller), NULL);
        } else if (n == 17 * ticks / 20) {
            must(n, "set_feedforward", INFINITY, 0.0f,
                 gfm_set_feedforward(&controller, INFINITY, &err), &err);
        } else if (n == 9 * ticks / 10) {
            must(n, "set_feedforward", 0.0f, 0.0f, gfm_set_feedforward(&controller, 0.0f, &err),
                 &err);
            must(n, "set_power_references", -0.3f, 0.0f,
                 gfm_set_power_references(&controller, -0.3f, 0.0f, &err), &err);
        }

        /* Sample. */
        GfmMeasurements m;
        for (int k = 0; k < 3; k++) {
            float ph = theta_g - (float)k * 2.0943951f;
            m.v_abc_v[k] = grid_amp * cosf(ph);
            m.i_abc_a[k] = i[k];
        }
        m.v_dc_v = v_dc;
        if (n == 3 * ticks / 10) {
            m.i_abc_a[0] = 3.0f * p.i_trip_pu * i_peak; /* overcurrent: a restart */
        }
        if (n == 3 * ticks / 4) {
            m.i_abc_a[1] = NAN; /* a broken sample: latched fault */
        }

        GfmOutput out;
        GfmResult r = gfm_tick(&controller, &m, &out);
        if (r != GFM_RESULT_OK) {
            fprintf(stderr, "tick %ld: gfm_tick returned %ld\n", n, (long)r);
            return 1;
        }
        printf("T %ld", n);
        for (int k = 0; k < 3; k++) printf(" %08lx", (unsigned long)bits(m.i_abc_a[k]));
        for (int k = 0; k < 3; k++) printf(" %08lx", (unsigned long)bits(m.v_abc_v[k]));
        printf(" %08lx", (unsigned long)bits(m.v_dc_v));
        for (int k = 0; k < 3; k++) printf(" %08lx", (unsigned long)bits(out.duty[k]));
        printf(" %lu %08lx %08lx %lu %lu %lu %lu", (unsigned long)out.gates_enabled,
               (unsigned long)bits(out.e_ref_d_v), (unsigned long)bits(out.e_ref_q_v),
               (unsigned long)out.status, (unsigned long)out.fault,
               (unsigned long)out.current_limited, (unsigned long)out.voltage_limited);
        {
            GfmSupervisorState sv;
            float p_r, q_r;
            if (gfm_get_supervisor(&controller, &sv) != GFM_RESULT_OK ||
                gfm_get_power_references_in_force(&controller, &p_r, &q_r) != GFM_RESULT_OK) {
                fprintf(stderr, "tick %ld: a getter failed\n", n);
                return 1;
            }
            printf(" %lu %lu %lu %lu %08lx %08lx", (unsigned long)sv.state,
                   (unsigned long)sv.fault, (unsigned long)sv.restarts_used,
                   (unsigned long)sv.restart_window_left_ticks, (unsigned long)bits(p_r),
                   (unsigned long)bits(q_r));
        }
        printf("\n");

        /* The plant over one period, with last tick's converter voltage
         * (the one-period computation delay). */
        for (int k = 0; k < 3; k++) {
            float di = (e_applied[k] - m.v_abc_v[k] - r_f * i[k]) / l_f;
            i[k] += ts * di;
        }
        float mean = (out.duty[0] + out.duty[1] + out.duty[2]) / 3.0f;
        for (int k = 0; k < 3; k++) {
            e_applied[k] = out.gates_enabled ? (out.duty[k] - mean) * v_dc : m.v_abc_v[k];
        }
        if (!out.gates_enabled) {
            for (int k = 0; k < 3; k++) i[k] = 0.0f;
        }
        theta_g += omega_g * ts;
        if (theta_g > (float)M_PI) theta_g -= 2.0f * (float)M_PI;
    }
    printf("X %ld\n", ticks);
    return failures == 0 ? 0 : 1;
}

/*
 * plmesh.c: the PLplot peer for scripts/bench-vs-peers.sh.
 *
 * Fills an N x N grid of one of the bench functions over x, z in -3..3 and draws it
 * with plmesh(..., DRAW_LINEXY): PLplot's own hidden-line-removed wireframe, the same
 * two line families horizon draws. No box, axes or labels, so that only the surface is
 * computed and drawn. The view is horizon's --view 30,30 (azimuth 30, elevation 30):
 * plw3d with alt = 30, az = 30 (PLplot's azimuth 0 also looks at the surface from the
 * -y side, our -z, and a positive azimuth moves the eye to the same side as ours; see
 * docs/performance.md).
 *
 *   cc -O2 -o plmesh scripts/plmesh.c $(pkg-config --cflags --libs plplot) -lm
 *   ./plmesh N FUNCTION -dev null                 # compute only
 *   ./plmesh N FUNCTION -dev svg -o /tmp/p.svg    # with SVG output
 *
 * FUNCTION: smooth = sin(x)*cos(z), stiff = tanh(50*x), pole = sin(1/x),
 *           spiky = sin(20*x)*sin(20*z), noisy = sin(37*x)*cos(41*z)+0.3*sin(97*x*z),
 *           corner = exp(-2*((x-1.5)^2+(z+1.5)^2)) (a bump near x = 1.5, z = -1.5, to
 *           check that both programs look at the surface from the same side).
 * Every other argument is a PLplot option (-dev, -o, -geometry, ...).
 *
 * Prints to standard error: "fill S plmesh S end S" in seconds (fill: sampling; plmesh:
 * hidden-line removal and handing the strokes to the device; end: plend, which finishes
 * and closes the output).
 */
#include <math.h>
#include <plplot.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double) t.tv_sec + 1e-9 * (double) t.tv_nsec;
}

static double f_smooth(double x, double z) { return sin(x) * cos(z); }
static double f_stiff(double x, double z) { (void) z; return tanh(50.0 * x); }
static double f_pole(double x, double z) { (void) z; return sin(1.0 / x); }
static double f_spiky(double x, double z) { return sin(20.0 * x) * sin(20.0 * z); }
static double f_corner(double x, double z)
{
    return exp(-2.0 * ((x - 1.5) * (x - 1.5) + (z + 1.5) * (z + 1.5)));
}
static double f_noisy(double x, double z)
{
    return sin(37.0 * x) * cos(41.0 * z) + 0.3 * sin(97.0 * x * z);
}

int main(int argc, char **argv)
{
    if (plparseopts(&argc, argv, PL_PARSE_FULL | PL_PARSE_SKIP) != 0 || argc != 3) {
        fprintf(stderr, "usage: %s N smooth|stiff|pole|spiky|noisy|corner [PLplot options]\n",
                argv[0]);
        return 2;
    }
    long n = strtol(argv[1], NULL, 10);
    if (n < 2 || n > 100000) {
        fprintf(stderr, "plmesh: N must be between 2 and 100000, got %s\n", argv[1]);
        return 2;
    }
    double (*f)(double, double);
    if (strcmp(argv[2], "smooth") == 0) {
        f = f_smooth;
    } else if (strcmp(argv[2], "stiff") == 0) {
        f = f_stiff;
    } else if (strcmp(argv[2], "pole") == 0) {
        f = f_pole;
    } else if (strcmp(argv[2], "spiky") == 0) {
        f = f_spiky;
    } else if (strcmp(argv[2], "noisy") == 0) {
        f = f_noisy;
    } else if (strcmp(argv[2], "corner") == 0) {
        f = f_corner;
    } else {
        fprintf(stderr, "plmesh: unknown function %s\n", argv[2]);
        return 2;
    }

    double t0 = now();
    PLFLT *x = malloc(sizeof(PLFLT) * (size_t) n);
    PLFLT *y = malloc(sizeof(PLFLT) * (size_t) n);
    PLFLT **z = NULL;
    plAlloc2dGrid(&z, (PLINT) n, (PLINT) n);
    if (x == NULL || y == NULL || z == NULL) {
        fprintf(stderr, "plmesh: out of memory\n");
        return 1;
    }
    for (long i = 0; i < n; i++) {
        /* The same spacing as horizon's grid::spaced: both ends exact. */
        double t = (double) i / (double) (n - 1);
        x[i] = i == n - 1 ? 3.0 : -3.0 * (1.0 - t) + 3.0 * t;
        y[i] = x[i];
    }
    double zmin = INFINITY, zmax = -INFINITY;
    for (long i = 0; i < n; i++) {
        for (long j = 0; j < n; j++) {
            /* PLplot's (x, y) plane is horizon's (x, z); its z is the height. */
            double v = f(x[i], y[j]);
            if (!isfinite(v)) {
                v = 0.0; /* plmesh has no notion of a hole */
            }
            z[i][j] = v;
            if (v < zmin) zmin = v;
            if (v > zmax) zmax = v;
        }
    }
    if (zmin == zmax) {
        zmin -= 1.0;
        zmax += 1.0;
    }
    double t1 = now();

    plinit();
    pladv(0);
    plvpor(0.0, 1.0, 0.0, 1.0);
    plwind(-1.0, 1.0, -1.0, 1.0);
    /* The box: x and z span 1.2 window units each, so that the projected box fits the
     * window, and the height spans 0.6: half the width, as horizon's default
     * --height 0.5 (y from -0.5 to 0.5 of a box 2 wide). */
    plw3d(1.2, 1.2, 0.6, -3.0, 3.0, -3.0, 3.0, zmin, zmax, 30.0, 30.0);
    plmesh(x, y, (PLFLT_MATRIX) z, (PLINT) n, (PLINT) n, DRAW_LINEXY);
    double t2 = now();
    plend();
    double t3 = now();

    fprintf(stderr, "fill %.6f plmesh %.6f end %.6f\n", t1 - t0, t2 - t1, t3 - t2);
    plFree2dGrid(z, (PLINT) n, (PLINT) n);
    free(x);
    free(y);
    return 0;
}

/* Times softik_ik_solve in a C loop: goals from a file, no Python in between.
 *
 *   ik_loop GOALS.bin REPEATS
 *
 * GOALS.bin holds count x SOFTIK_N doubles (row-major). Every goal is solved REPEATS times in
 * turn, five runs; prints the median nanoseconds per goal of the monotonic clock and of this
 * thread's CPU clock, and a checksum of the objectives so the loop cannot be optimised away. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "softik_ik.h"

static double now_ns(clockid_t clock)
{
    struct timespec t;
    clock_gettime(clock, &t);
    return 1e9 * (double)t.tv_sec + (double)t.tv_nsec;
}

static int by_value(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv)
{
    FILE *fh;
    long count, size, i, rep, repeats;
    double *goals, wall[5], cpu[5], sum = 0;
    int run;
    if (argc != 3 || !(fh = fopen(argv[1], "rb"))) {
        fprintf(stderr, "usage: ik_loop GOALS.bin REPEATS\n");
        return 2;
    }
    fseek(fh, 0, SEEK_END);
    size = ftell(fh);
    fseek(fh, 0, SEEK_SET);
    count = size / (long)(sizeof(double) * SOFTIK_N);
    repeats = atol(argv[2]);
    goals = malloc((size_t)size);
    if (!goals || fread(goals, sizeof(double), (size_t)(count * SOFTIK_N), fh) != (size_t)(count * SOFTIK_N)) return 2;
    fclose(fh);
    for (run = 0; run < 5; ++run) {
        double w0 = now_ns(CLOCK_MONOTONIC), c0 = now_ns(CLOCK_THREAD_CPUTIME_ID);
        for (rep = 0; rep < repeats; ++rep)
            for (i = 0; i < count; ++i) {
                double alpha[SOFTIK_P], objective;
                int region;
                softik_ik_solve(goals + i * SOFTIK_N, 0, alpha, &objective, &region);
                sum += objective;
            }
        wall[run] = (now_ns(CLOCK_MONOTONIC) - w0) / (double)(count * repeats);
        cpu[run] = (now_ns(CLOCK_THREAD_CPUTIME_ID) - c0) / (double)(count * repeats);
    }
    qsort(wall, 5, sizeof(double), by_value);
    qsort(cpu, 5, sizeof(double), by_value);
    printf("%.1f %.1f %.17g\n", wall[2], cpu[2], sum);
    free(goals);
    return 0;
}

// Counts the floating-point operations of softik_ik_solve: the generated softik_ik.c is also
// C++, so it is compiled here with softik_real = Counted, a double whose operators count.
//
//   ik_count GOALS.bin   ->  "adds muls divs sqrts compares" per goal (means over the file)
#include <cmath>
#include <cstdio>
#include <cstdlib>

static long long n_add, n_mul, n_div, n_sqrt, n_cmp;

struct Counted {
    double v;
    Counted(double x = 0) : v(x) {}
    Counted &operator+=(Counted o) { ++n_add; v += o.v; return *this; }
    Counted &operator-=(Counted o) { ++n_add; v -= o.v; return *this; }
    Counted &operator*=(Counted o) { ++n_mul; v *= o.v; return *this; }
    Counted &operator/=(Counted o) { ++n_div; v /= o.v; return *this; }
    Counted operator-() const { return Counted(-v); }
    explicit operator float() const { return float(v); }  // the float build's sqrtf branch (not taken)
};
static Counted operator+(Counted a, Counted b) { ++n_add; return Counted(a.v + b.v); }
static Counted operator-(Counted a, Counted b) { ++n_add; return Counted(a.v - b.v); }
static Counted operator*(Counted a, Counted b) { ++n_mul; return Counted(a.v * b.v); }
static Counted operator/(Counted a, Counted b) { ++n_div; return Counted(a.v / b.v); }
static bool operator<(Counted a, Counted b) { ++n_cmp; return a.v < b.v; }
static bool operator>(Counted a, Counted b) { ++n_cmp; return a.v > b.v; }
static bool operator<=(Counted a, Counted b) { ++n_cmp; return a.v <= b.v; }
static bool operator>=(Counted a, Counted b) { ++n_cmp; return a.v >= b.v; }
static bool operator==(Counted a, Counted b) { ++n_cmp; return a.v == b.v; }
static Counted sqrt(Counted a) { ++n_sqrt; return Counted(std::sqrt(a.v)); }
static bool isinf(Counted a) { ++n_cmp; return std::isinf(a.v); }
static bool isnan(Counted a) { ++n_cmp; return std::isnan(a.v); }

#define SOFTIK_REAL Counted
#define SOFTIK_REAL_IS_DOUBLE_ 1  // Counted is a double: take the double build's path
#include "softik_ik.c"

int main(int argc, char **argv)
{
    if (argc != 2) return 2;
    FILE *fh = std::fopen(argv[1], "rb");
    if (!fh) return 2;
    double row[SOFTIK_N];
    long count = 0;
    while (std::fread(row, sizeof(double), SOFTIK_N, fh) == SOFTIK_N) {
        Counted g[SOFTIK_N], alpha[SOFTIK_P], objective;
        int region;
        for (int i = 0; i < SOFTIK_N; ++i) g[i] = row[i];
        softik_ik_solve(g, 0, alpha, &objective, &region);
        ++count;
    }
    std::fclose(fh);
    if (!count) return 2;
    std::printf("%.1f %.1f %.1f %.1f %.1f\n", double(n_add) / count, double(n_mul) / count,
                double(n_div) / count, double(n_sqrt) / count, double(n_cmp) / count);
    return 0;
}

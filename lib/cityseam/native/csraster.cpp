// csraster: the z-buffer rasteriser behind cityseam.export.quality_report.render_surface (the report's picture of
// the surface), so that a picture of millions of triangles takes a fraction of a second.
//
// The caller projects (orthographic view), culls back faces and shades; this file only draws:
//  - vertices are given in output pixels (x right, y down; pixel (i, j) covers [i, i+1) x [j, j+1))
//    with a depth each (larger = farther), linear over a triangle (exact for an orthographic view);
//  - each output pixel is ss x ss samples at the centres of its sub-cells; a sample belongs to a
//    triangle when it is strictly inside, or on an edge that the tie rule gives to this triangle:
//    the edge functions are evaluated with the lower vertex index first, so the two triangles of a
//    shared edge get exactly opposite values and a sample is never drawn by both or by neither
//    (no cracks, no double coverage);
//  - the nearest sample wins (z-buffer; on equal depth the triangle drawn first);
//  - a sample closer than edge_px output pixels to its triangle's edge takes edge_shade x the
//    colour (the mesh lines, as matplotlib's darker polygon edges did);
//  - the output pixel is the mean of its samples, white where no triangle is.
// The image is drawn in bands of kBand output rows, each with its own small buffer (it stays in the
// cache; a full-image buffer at 3 x 3 samples is ~60 MB and nearly every triangle row missed it),
// on up to `threads` threads; a triangle is drawn in each band it reaches, clipped to the band.
//
// C interface (ctypes, see cityseam/native/__init__.py): csm_raster.
#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <limits>
#include <thread>
#include <vector>

namespace {

constexpr int64_t kBand = 16;  // output rows per band

struct Sample {  // one entry of the z-buffer: the nearest depth so far and its colour
    float z;
    std::array<uint8_t, 4> rgb;
};

struct Edge {  // E(x, y) = a x + b y + c, > 0 inside; distance to the edge = E * inv_len
    double a, b, c, inv_len;
    bool owns_zero;  // a sample exactly on the edge belongs to this triangle
};

// The edge p -> q of a triangle whose inside is on its E > 0 side (flip: the triangle is clockwise),
// computed from the vertex with the lower index, so that the neighbour across the edge (the same two
// vertices, the inside on the other side) gets exactly -E.
inline Edge make_edge(int64_t ip, const double* p, int64_t iq, const double* q, bool flip) {
    const double *u = p, *v = q;
    double s = 1.0;
    if (iq < ip) {
        std::swap(u, v);
        s = -1.0;
    }
    if (flip) s = -s;
    // E(x, y) = s (v - u) x ((x, y) - u) = s ((vx - ux)(y - uy) - (vy - uy)(x - ux))
    const double dx = v[0] - u[0], dy = v[1] - u[1];
    Edge e;
    e.a = -s * dy;
    e.b = s * dx;
    e.c = s * (dy * u[0] - dx * u[1]);
    const double len = std::sqrt(dx * dx + dy * dy);
    e.inv_len = len > 0 ? 1.0 / len : 0.0;
    // the tie rule, antisymmetric in (a, b): exactly one of the two triangles of an edge owns it
    e.owns_zero = e.a > 0 || (e.a == 0 && e.b > 0);
    return e;
}

struct Raster {
    int64_t nv, nt;
    const double* xyz;
    const int64_t* F;
    const uint8_t* rgb;
    int64_t width, height, ss, W;
    double edge_s, shade;

    bool corners(int64_t t, double p[3][3], int64_t id[3]) const {
        for (int c = 0; c < 3; ++c) {
            id[c] = F[3 * t + c];
            if (id[c] < 0 || id[c] >= nv) return false;
            p[c][0] = xyz[3 * id[c]] * double(ss);
            p[c][1] = xyz[3 * id[c] + 1] * double(ss);
            p[c][2] = xyz[3 * id[c] + 2];
        }
        return true;
    }

    // the sample rows [y0, y1] a triangle can cover (y1 < y0: none)
    void rows(const double p[3][3], int64_t& y0, int64_t& y1) const {
        const double ymin = std::min({p[0][1], p[1][1], p[2][1]}), ymax = std::max({p[0][1], p[1][1], p[2][1]});
        y0 = 0;
        y1 = -1;
        if (!(ymax >= 0.5 && ymin <= double(height * ss) - 0.5)) return;  // also NaN
        y0 = std::max<int64_t>(0, int64_t(std::ceil(ymin - 0.5)));
        y1 = std::min<int64_t>(height * ss - 1, int64_t(std::floor(ymax - 0.5)));
    }

    // draw triangle t into the band buffer of sample rows [r0, r0 + nrows); returns the samples won
    int64_t draw(int64_t t, Sample* buf, int64_t r0, int64_t nrows) const {
        double p[3][3];
        int64_t id[3];
        if (!corners(t, p, id)) return 0;
        const double area = (p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[2][0] - p[0][0]) * (p[1][1] - p[0][1]);
        if (!(std::fabs(area) > 0) || !std::isfinite(area)) return 0;  // edge-on, degenerate or NaN
        int64_t y0, y1;
        rows(p, y0, y1);
        y0 = std::max(y0, r0);
        y1 = std::min(y1, r0 + nrows - 1);
        const double xmin = std::min({p[0][0], p[1][0], p[2][0]}), xmax = std::max({p[0][0], p[1][0], p[2][0]});
        if (y0 > y1 || !(xmax >= 0.5 && xmin <= double(W) - 0.5)) return 0;
        const int64_t x0 = std::max<int64_t>(0, int64_t(std::ceil(xmin - 0.5)));
        const int64_t x1 = std::min<int64_t>(W - 1, int64_t(std::floor(xmax - 0.5)));
        const bool flip = area < 0;
        // e[c]: the edge opposite corner c, E = area x corner c's barycentric coordinate
        const Edge e[3] = {make_edge(id[1], p[1], id[2], p[2], flip), make_edge(id[2], p[2], id[0], p[0], flip),
                           make_edge(id[0], p[0], id[1], p[1], flip)};
        const double inv_area = 1.0 / std::fabs(area);
        const double inv_a[3] = {e[0].a != 0 ? 1.0 / e[0].a : 0.0, e[1].a != 0 ? 1.0 / e[1].a : 0.0,
                                 e[2].a != 0 ? 1.0 / e[2].a : 0.0};
        const uint8_t* c3 = rgb + 3 * t;
        const std::array<uint8_t, 4> col = {c3[0], c3[1], c3[2], 0};
        const std::array<uint8_t, 4> dark = {uint8_t(std::lround(c3[0] * shade)), uint8_t(std::lround(c3[1] * shade)),
                                             uint8_t(std::lround(c3[2] * shade)), 0};
        // the depth is linear: z = zx x + zrow(y)
        const double zx = (e[0].a * p[0][2] + e[1].a * p[1][2] + e[2].a * p[2][2]) * inv_area;
        int64_t won = 0;
        for (int64_t y = y0; y <= y1; ++y) {
            const double sy = double(y) + 0.5;
            // the row's span where every edge function can be >= 0: sample x is inside edge c for
            // x > -B/a - 0.5 (a > 0) or x < -B/a - 0.5 (a < 0); rounded outwards, the exact test below
            // decides (the crossing's rounding error is far below a sample within the bounding box)
            double lo = double(x0), hi = double(x1);
            double B[3];
            for (int c = 0; c < 3; ++c) {
                B[c] = e[c].b * sy + e[c].c;
                if (e[c].a > 0) lo = std::max(lo, std::floor(-B[c] * inv_a[c] - 0.5));
                else if (e[c].a < 0) hi = std::min(hi, std::ceil(-B[c] * inv_a[c] - 0.5));
                else if (B[c] < 0) hi = lo - 1.0;
            }
            if (!(lo <= hi)) continue;
            const double zrow = (B[0] * p[0][2] + B[1] * p[1][2] + B[2] * p[2][2]) * inv_area;
            Sample* row = buf + (y - r0) * W;
            for (int64_t x = int64_t(lo), xb = int64_t(hi); x <= xb; ++x) {
                const double sx = double(x) + 0.5;
                const double w0 = e[0].a * sx + B[0], w1 = e[1].a * sx + B[1], w2 = e[2].a * sx + B[2];
                // one branch, not six (tiny triangles: the outcome is hard to predict)
                if (!(((w0 > 0) | ((w0 == 0) & e[0].owns_zero)) & ((w1 > 0) | ((w1 == 0) & e[1].owns_zero)) &
                      ((w2 > 0) | ((w2 == 0) & e[2].owns_zero))))
                    continue;
                const float z = float(zx * sx + zrow);
                if (!(z < row[x].z)) continue;
                won += std::isinf(row[x].z);
                const double d = std::min({w0 * e[0].inv_len, w1 * e[1].inv_len, w2 * e[2].inv_len});
                row[x] = Sample{z, d < edge_s ? dark : col};
            }
        }
        return won;
    }
};

}  // namespace

extern "C" {

// Draw nt triangles F (nt,3) over nv vertices xyz (nv,3: x, y in output pixels, depth) with colours
// rgb (nt,3) into out (height, width, 3), ss x ss samples per pixel, on up to `threads` threads;
// samples closer than edge_px (output pixels) to their triangle's edge get edge_shade x the colour.
// Returns the number of samples covered by a triangle, or -1 when out of memory. Never throws.
int64_t csm_raster(int64_t nv, const double* xyz, int64_t nt, const int64_t* F, const uint8_t* rgb, int width,
                   int height, int ss, double edge_px, double edge_shade, int threads, uint8_t* out) try {
    if (width <= 0 || height <= 0) return 0;
    ss = std::max(ss, 1);
    Raster R{nv, std::max<int64_t>(nt, 0), xyz, F, rgb, width, height, ss, int64_t(width) * ss,
             edge_px * ss, std::min(std::max(edge_shade, 0.0), 1.0)};
    // the triangles of each band (a stable counting sort: in the surface's order within a band)
    const int64_t nb = (R.height + kBand - 1) / kBand, band_s = kBand * ss;
    std::vector<int64_t> start(size_t(nb + 1), 0);
    auto bands = [&](int64_t t, int64_t& b0, int64_t& b1) {
        double p[3][3];
        int64_t id[3], y0, y1;
        b0 = 0;
        b1 = -1;
        if (!R.corners(t, p, id)) return;
        R.rows(p, y0, y1);
        if (y0 <= y1) {
            b0 = y0 / band_s;
            b1 = y1 / band_s;
        }
    };
    for (int64_t t = 0, b0, b1; t < R.nt; ++t) {
        bands(t, b0, b1);
        for (int64_t b = b0; b <= b1; ++b) ++start[size_t(b + 1)];
    }
    for (size_t b = 1; b < start.size(); ++b) start[b] += start[b - 1];
    std::vector<int64_t> list(size_t(start.back())), fill(start.begin(), start.end() - 1);
    for (int64_t t = 0, b0, b1; t < R.nt; ++t) {
        bands(t, b0, b1);
        for (int64_t b = b0; b <= b1; ++b) list[size_t(fill[size_t(b)]++)] = t;
    }
    // each band: draw its triangles, then each output pixel is the mean of its ss x ss samples
    const int n = ss * ss;
    std::vector<uint8_t> mean(size_t(255 * n + 1));  // sum -> round(sum / n)
    for (size_t s = 0; s < mean.size(); ++s) mean[s] = uint8_t((int(s) + n / 2) / n);
    std::atomic<int64_t> next{0}, covered{0};
    std::atomic<bool> failed{false};
    auto work = [&]() noexcept {
        std::vector<Sample> buf;
        try {
            buf.resize(size_t(band_s * R.W));
        } catch (...) {
            failed = true;
            return;
        }
        int64_t won = 0;
        for (int64_t b; (b = next.fetch_add(1)) < nb;) {
            const int64_t r0 = b * band_s, nrows = std::min(band_s, R.height * ss - r0);
            std::fill(buf.begin(), buf.end(), Sample{std::numeric_limits<float>::infinity(), {255, 255, 255, 0}});
            for (int64_t k = start[size_t(b)]; k < start[size_t(b + 1)]; ++k) won += R.draw(list[size_t(k)], buf.data(), r0, nrows);
            for (int64_t j = r0 / ss; j < (r0 + nrows) / ss; ++j) {
                for (int64_t i = 0; i < R.width; ++i) {
                    int sum[3] = {0, 0, 0};
                    for (int64_t y = j * ss; y < (j + 1) * ss; ++y) {
                        const Sample* row = &buf[size_t((y - r0) * R.W + i * ss)];
                        for (int x = 0; x < ss; ++x) {
                            sum[0] += row[x].rgb[0];
                            sum[1] += row[x].rgb[1];
                            sum[2] += row[x].rgb[2];
                        }
                    }
                    uint8_t* o = out + 3 * (j * R.width + i);
                    for (int c = 0; c < 3; ++c) o[c] = mean[size_t(sum[c])];
                }
            }
        }
        covered += won;
    };
    const int nth = int(std::max<int64_t>(1, std::min<int64_t>(threads, nb)));
    std::vector<std::thread> pool;
    for (int k = 1; k < nth; ++k) pool.emplace_back(work);
    work();
    for (auto& th : pool) th.join();
    return failed ? -1 : covered.load();
} catch (...) {  // std::bad_alloc: the band lists, or a thread that could not start
    return -1;
}

}  // extern "C"

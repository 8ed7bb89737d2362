// cscheck: the surface checks of cityseam.surface that look at pairs of triangles, and the ground's
// bilinear sampler (cityseam.ingest.dem.Ground.sample), compiled.
//
// csm_self_intersections counts the pairs of triangles of different patches that cross each other
// and share no vertex, with the same rules and the same arithmetic as
// cityseam.surface's _self_intersections (the numpy version, kept as the fallback and as the
// reference the tests compare with), so the same count:
//  - when there is terrain (patch 0) and there are buildings, a building triangle is checked only
//    where it reaches down to the highest terrain point around it (a 2D grid of cells 4 x cell,
//    dilated by one cell, marked at the four corner cells of each terrain triangle's box);
//  - candidate pairs share a cell of a uniform 3D grid (cell, m) over the triangles' boxes; a pair
//    sharing several cells is taken in the one where, along each axis, one of the two boxes
//    starts; its boxes must overlap (within eps) along every axis;
//  - a pair crosses when one of its 6 edge-triangle segment tests (Moller-Trumbore, strictly
//    inside: 1e-7 in the barycentric coordinates and along the segment) hits.
// The grid and the box tests take the kept triangles' boxes in floats, rounded outwards (each
// holds the exact box, and rounding is monotonic: every pair whose exact boxes overlap is still a
// candidate, in one cell; a few more are tested). Only the kept triangles get a box, in 24 bytes
// instead of 48: far less memory to fault in than double boxes of every triangle.
//
// csm_edge_table counts the triangles on every undirected edge (cityseam.surface's _edge_table),
// csm_measures gives each triangle's area, Qt and |n_z| with the arithmetic of
// cityseam.core.geometry.triangle_measures (the same bits), csm_orient finds the triangles to turn
// (cityseam.surface's _orient) and csm_terrain_dev the terrain's deviations from the ground
// (cityseam.surface's terrain_fit, the same bits).
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <limits>
#include <thread>
#include <vector>

namespace {

struct V3 {
    double x, y, z;
};

inline V3 sub(const V3& a, const V3& b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
inline V3 cross(const V3& a, const V3& b) {
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
inline double dot(const V3& a, const V3& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline double len(const V3& a) { return std::sqrt(a.x * a.x + a.y * a.y + a.z * a.z); }

// segment p0-p1 crosses the inside of triangle abc (as stitch._segment_hits_triangle)
bool segment_hits(const V3& p0, const V3& p1, const V3& a, const V3& b, const V3& c) {
    const V3 d = sub(p1, p0), e1 = sub(b, a), e2 = sub(c, a);
    const V3 h = cross(d, e2);
    const double det = dot(e1, h);
    const double scale = len(e1) * len(e2) * len(d);
    if (!(std::abs(det) > 1e-12 * std::max(scale, 1e-300))) return false;
    const double inv = 1.0 / det;
    const V3 s = sub(p0, a);
    const double u = dot(s, h) * inv;
    const V3 qv = cross(s, e1);
    const double v = dot(d, qv) * inv;
    const double t = dot(e2, qv) * inv;
    const double tol = 1e-7;
    return u > tol && v > tol && u + v < 1 - tol && t > tol && t < 1 - tol;
}

// how many parts (threads) to split n items into: up to threads, each of at least 50,000
inline int parts_of(int64_t n, int threads) { return std::max(1, std::min<int>(threads, int(n / 50000) + 1)); }

// part(k, t0, t1) for the nth contiguous parts [n k / nth, n (k + 1) / nth) of [0, n), one per thread
template <class F>
void in_parts(int nth, int64_t n, const F& part) {
    std::vector<std::thread> pool;
    for (int k = 1; k < nth; ++k) pool.emplace_back(part, k, n * k / nth, n * (k + 1) / nth);
    part(0, int64_t(0), n / nth);
    for (auto& th : pool) th.join();
}

// part(t0, t1) over [0, n) in contiguous chunks of at least 50,000, one per thread (up to threads)
template <class F>
void in_chunks(int64_t n, int threads, const F& part) {
    in_parts(parts_of(n, threads), n, [&](int, int64_t t0, int64_t t1) { part(t0, t1); });
}

// a triangle's box in floats, rounded outwards: it holds the exact (double) box, so it overlaps
// wherever that does
struct FBox {
    float lo[3], hi[3];
};

inline float down(double v) {
    const float f = float(v);
    return double(f) > v ? std::nextafter(f, -std::numeric_limits<float>::infinity()) : f;
}
inline float up(double v) {
    const float f = float(v);
    return double(f) < v ? std::nextafter(f, std::numeric_limits<float>::infinity()) : f;
}

class Checker {
public:
    Checker(const double* V, int64_t nf, const int64_t* F, const int64_t* patch)
        : V_(V), F_(F), patch_(patch), nf_(nf) {}

    // the triangles to check (the surface's _near_terrain), from their exact boxes (computed on the
    // fly: double boxes of every triangle would take 48 bytes each), with the float boxes of those kept (for
    // count); in contiguous chunks on up to threads threads, joined in chunk order
    std::vector<uint32_t> kept(double cell, double eps, int threads) {
        const int nth = parts_of(nf_, threads);
        struct Part {
            double bx = kInf, by = kInf, ex = -kInf, ey = -kInf;
            bool terr = false, bld = false;
            std::vector<double> zmax;
            size_t n = 0, at = 0;  // triangles kept, the first one's place in the result
        };
        std::vector<Part> parts(static_cast<size_t>(nth));
        auto each_part = [&](auto&& part) {  // part(its Part, t0, t1) over the triangles
            in_parts(nth, nf_, [&](int k, int64_t t0, int64_t t1) { part(parts[size_t(k)], t0, t1); });
        };
        each_part([&](Part& pt, int64_t t0, int64_t t1) {
            for (int64_t t = t0; t < t1; ++t) {
                (patch_[t] == 0 ? pt.terr : pt.bld) = true;
                V3 l, h;
                box(t, l, h);
                pt.bx = std::min(pt.bx, l.x);
                pt.by = std::min(pt.by, l.y);
                pt.ex = std::max(pt.ex, h.x);
                pt.ey = std::max(pt.ey, h.y);
            }
        });
        bool terr = false, bld = false;
        double bx = kInf, by = kInf, ex = -kInf, ey = -kInf;
        for (const Part& pt : parts) {
            terr = terr || pt.terr;
            bld = bld || pt.bld;
            bx = std::min(bx, pt.bx);
            by = std::min(by, pt.by);
            ex = std::max(ex, pt.ex);
            ey = std::max(ey, pt.ey);
        }
        const bool all = !(terr && bld);
        const double c2 = 4.0 * cell;
        // v >= base (the smallest of the boxes' bottoms), so floor is the truncation (not a libm call)
        auto ij = [&](double v, double base) { return int64_t((v - base) / c2); };
        // the largest cell index of any box's top (floor is monotonic: the largest top's)
        const int64_t sx = all ? 1 : std::max<int64_t>(0, ij(ex, bx)) + 3;
        const int64_t sy = all ? 1 : std::max<int64_t>(0, ij(ey, by)) + 3;
        auto corners = [&](const V3& l, const V3& h, int64_t out[4]) {
            const int64_t i0 = std::min(ij(l.x, bx), sx - 1), i1 = std::min(ij(h.x, bx), sx - 1);
            const int64_t j0 = std::min(ij(l.y, by), sy - 1), j1 = std::min(ij(h.y, by), sy - 1);
            out[0] = i0 * sy + j0;
            out[1] = i0 * sy + j1;
            out[2] = i1 * sy + j0;
            out[3] = i1 * sy + j1;
        };
        std::vector<double> dil(size_t(sx * sy), -kInf);
        if (!all) {
            each_part([&](Part& pt, int64_t t0, int64_t t1) {
                pt.zmax.assign(size_t(sx * sy), -kInf);
                int64_t c[4];
                for (int64_t t = t0; t < t1; ++t) {
                    if (patch_[t] != 0) continue;
                    V3 l, h;
                    box(t, l, h);
                    corners(l, h, c);
                    for (int64_t k : c) pt.zmax[size_t(k)] = std::max(pt.zmax[size_t(k)], h.z);
                }
            });
            std::vector<double>& zmax = parts[0].zmax;
            for (size_t k = 1; k < parts.size(); ++k)
                for (size_t c = 0; c < zmax.size(); ++c) zmax[c] = std::max(zmax[c], parts[k].zmax[c]);
            for (int64_t i = 0; i < sx; ++i)
                for (int64_t j = 0; j < sy; ++j) {
                    double m = -kInf;
                    for (int64_t a = -1; a <= 1; ++a)
                        for (int64_t b = -1; b <= 1; ++b) {
                            const int64_t ii = i + a, jj = j + b;
                            if (ii >= 0 && ii < sx && jj >= 0 && jj < sy) m = std::max(m, zmax[size_t(ii * sy + jj)]);
                        }
                    dil[size_t(i * sy + j)] = m;
                }
            for (Part& pt : parts) std::vector<double>().swap(pt.zmax);
        }
        // which to keep (a byte each), then their boxes straight into place: no growing vectors,
        // whose fresh pages cost more than the boxes
        std::vector<uint8_t> keep(size_t(nf_), 0);
        each_part([&](Part& pt, int64_t t0, int64_t t1) {
            int64_t c[4];
            for (int64_t t = t0; t < t1; ++t) {
                bool k = all || patch_[t] == 0;
                if (!k) {
                    V3 l, h;
                    box(t, l, h);
                    corners(l, h, c);
                    for (int64_t e : c) k = k || l.z <= dil[size_t(e)] + eps;
                }
                keep[size_t(t)] = k;
                pt.n += k;
            }
        });
        size_t n = 0;
        for (Part& pt : parts) {
            pt.at = n;
            n += pt.n;
        }
        std::vector<uint32_t> out(n);
        boxes_.resize(n);
        each_part([&](Part& pt, int64_t t0, int64_t t1) {
            size_t q = pt.at;
            for (int64_t t = t0; t < t1; ++t) {
                if (!keep[size_t(t)]) continue;
                V3 l, h;
                box(t, l, h);
                out[q] = uint32_t(t);
                boxes_[q++] = {{down(l.x), down(l.y), down(l.z)}, {up(h.x), up(h.y), up(h.z)}};
            }
        });
        return out;
    }

    // tris: kept(), whose float boxes it made; the grid, its entries and the box tests on these
    // (each holds its exact box: the same crossing pairs pass, a few more candidates are tested)
    int64_t count(const std::vector<uint32_t>& tris, double cell, double eps, int threads) const {
        bool any_building = false;
        for (uint32_t t : tris) any_building = any_building || patch_[t] != 0;
        if (!any_building) return 0;
        // a coarser grid while the boxes would fill too many cells
        V3 base{kInf, kInf, kInf};
        for (const FBox& b : boxes_) base = {std::min(base.x, double(b.lo[0])), std::min(base.y, double(b.lo[1])),
                                            std::min(base.z, double(b.lo[2]))};
        const size_t m = boxes_.size();
        std::vector<Entry> ent;
        for (;;) {
            int64_t n = 0;
            int64_t dx = 0, dy = 0, dz = 0;
            for (size_t i = 0; i < m; ++i) {
                int64_t a[3], b[3];
                cells(i, base, cell, a, b);
                n += (b[0] - a[0] + 1) * (b[1] - a[1] + 1) * (b[2] - a[2] + 1);
                dx = std::max(dx, b[0] + 1);
                dy = std::max(dy, b[1] + 1);
                dz = std::max(dz, b[2] + 1);
            }
            const double n_cells = double(dx) * double(dy) * double(dz);
            if (n > std::max<int64_t>(8 * int64_t(m), 1 << 20) || n_cells > 4e18) {
                cell *= 2;
                continue;
            }
            ent.reserve(size_t(n));  // at most n (the terrain's only where a building's are)
            // the buildings' entries first; the terrain's only in cells that hold a building entry
            std::vector<int64_t> used;  // sorted cells of building entries (or marks, below)
            const bool dense = n_cells <= 6.4e7;
            std::vector<char> mark(dense ? size_t(n_cells) : 0, 0);
            for (int pass = 0; pass < 2; ++pass) {
                for (size_t q = 0; q < m; ++q) {
                    const int64_t p = patch_[tris[q]];
                    if ((p == 0) != (pass == 1)) continue;
                    int64_t a[3], b[3];
                    cells(q, base, cell, a, b);
                    for (int64_t i = a[0]; i <= b[0]; ++i)
                        for (int64_t j = a[1]; j <= b[1]; ++j)
                            for (int64_t k = a[2]; k <= b[2]; ++k) {
                                const int64_t c = (i * dy + j) * dz + k;
                                if (pass == 1 && !(dense ? mark[size_t(c)] != 0 : std::binary_search(used.begin(), used.end(), c)))
                                    continue;
                                const uint64_t first = uint64_t((i == a[0]) | ((j == a[1]) << 1) | ((k == a[2]) << 2));
                                ent.push_back({c, (uint64_t(p) << 35) | (uint64_t(q) << 3) | first});
                            }
                }
                if (pass == 0 && dense) {
                    for (const Entry& e : ent) mark[size_t(e.cell)] = 1;
                } else if (pass == 0) {
                    for (const Entry& e : ent) used.push_back(e.cell);
                    std::sort(used.begin(), used.end());
                    used.erase(std::unique(used.begin(), used.end()), used.end());
                }
            }
            break;
        }
        // sorted by (cell, patch, triangle), a total order: on two threads, the halves sorted apart
        // and merged, the same order as one sort
        auto less = [](const Entry& x, const Entry& y) { return x.cell != y.cell ? x.cell < y.cell : x.key < y.key; };
        if (threads > 1 && ent.size() > 200000) {
            const auto mid = ent.begin() + std::ptrdiff_t(ent.size() / 2);
            std::thread other([&] { std::sort(mid, ent.end(), less); });
            std::sort(ent.begin(), mid, less);
            other.join();
            std::inplace_merge(ent.begin(), mid, ent.end(), less);
        } else {
            std::sort(ent.begin(), ent.end(), less);
        }
        // runs of one cell that hold a building entry and something of a lower patch
        std::vector<std::pair<size_t, size_t>> runs;
        for (size_t i = 0; i < ent.size();) {
            size_t j = i;
            while (j < ent.size() && ent[j].cell == ent[i].cell) ++j;
            if (ent[j - 1].patch() != ent[i].patch()) runs.push_back({i, j});
            i = j;
        }
        std::atomic<size_t> next(0);
        std::atomic<int64_t> hits(0);
        auto work = [&]() {
            int64_t local = 0;
            for (;;) {
                const size_t r = next.fetch_add(64);
                if (r >= runs.size()) break;
                for (size_t q = r; q < std::min(runs.size(), r + 64); ++q) {
                    const auto [i0, i1] = runs[q];
                    for (size_t a = i0; a < i1; ++a) {
                        if (ent[a].patch() == 0) continue;
                        for (size_t b = i0; b < i1 && ent[b].patch() < ent[a].patch(); ++b) {
                            if ((ent[a].first() | ent[b].first()) != 7) continue;
                            if (!overlap(ent[a].q(), ent[b].q(), eps)) continue;
                            if (crosses(tris[ent[a].q()], tris[ent[b].q()])) ++local;
                        }
                    }
                }
            }
            hits += local;
        };
        const int nth = std::max(1, std::min<int>(threads, int(runs.size() / 256) + 1));
        std::vector<std::thread> pool;
        for (int k = 1; k < nth; ++k) pool.emplace_back(work);
        work();
        for (auto& th : pool) th.join();
        return hits.load();
    }

private:
    // a kept triangle in a grid cell: key = patch << 35 | q << 3 | first (q: its place in kept();
    // bit k of first: the cell is where its box starts along axis k), so (cell, key) sorts by
    // (cell, patch, triangle) in 16 bytes
    struct Entry {
        int64_t cell;
        uint64_t key;
        int64_t patch() const { return int64_t(key >> 35); }
        size_t q() const { return size_t((key >> 3) & 0xFFFFFFFFull); }
        unsigned first() const { return unsigned(key & 7); }
    };
    static constexpr double kInf = std::numeric_limits<double>::infinity();

    V3 vert(int64_t i) const { return {V_[3 * i], V_[3 * i + 1], V_[3 * i + 2]}; }

    void box(int64_t t, V3& l, V3& h) const {
        const V3 a = vert(F_[3 * t]), b = vert(F_[3 * t + 1]), c = vert(F_[3 * t + 2]);
        l = {std::min(std::min(a.x, b.x), c.x), std::min(std::min(a.y, b.y), c.y), std::min(std::min(a.z, b.z), c.z)};
        h = {std::max(std::max(a.x, b.x), c.x), std::max(std::max(a.y, b.y), c.y), std::max(std::max(a.z, b.z), c.z)};
    }

    void cells(size_t q, const V3& base, double cell, int64_t a[3], int64_t b[3]) const {
        const FBox& x = boxes_[q];
        const double o[3] = {base.x, base.y, base.z};
        for (int k = 0; k < 3; ++k) {
            // >= 0 (base: the smallest of the boxes' bottoms): floor is the truncation
            a[k] = int64_t((double(x.lo[k]) - o[k]) / cell);
            b[k] = int64_t((double(x.hi[k]) - o[k]) / cell);
        }
    }

    bool overlap(size_t a, size_t b, double eps) const {
        const FBox &x = boxes_[a], &y = boxes_[b];
        for (int k = 0; k < 3; ++k)
            if (!(double(x.lo[k]) <= double(y.hi[k]) + eps && double(y.lo[k]) <= double(x.hi[k]) + eps)) return false;
        return true;
    }

    bool crosses(int64_t a, int64_t b) const {
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j)
                if (F_[3 * a + i] == F_[3 * b + j]) return false;
        for (int pass = 0; pass < 2; ++pass) {
            const int64_t s = pass ? b : a, t = pass ? a : b;
            const V3 A = vert(F_[3 * t]), B = vert(F_[3 * t + 1]), C = vert(F_[3 * t + 2]);
            for (int k = 0; k < 3; ++k)
                if (segment_hits(vert(F_[3 * s + k]), vert(F_[3 * s + (k + 1) % 3]), A, B, C)) return true;
        }
        return false;
    }

    const double* V_;
    const int64_t* F_;
    const int64_t* patch_;
    int64_t nf_;
    std::vector<FBox> boxes_;  // of the triangles kept() returned, in its order
};


// csm_edge_table's work (Idx: the integer type of its rows and columns): a counting sort by the
// smaller vertex, then a sort of each (short) row, on up to threads threads, each taking the rows
// of one range of vertices (each reads all of F, and writes only its rows)
template <class Idx>
int64_t edge_table(int64_t nf, const int64_t* F, int64_t nv, int64_t* stats, int64_t* once, int64_t cap, int threads) {
    const int nth = parts_of(nf, threads);  // threads by the triangles' count; parts by vertex range
    std::vector<Idx> start(size_t(nv) + 1, 0);
    std::atomic<bool> bad(false);
    in_parts(nth, nv, [&](int, int64_t lo, int64_t hi) {
        for (int64_t t = 0; t < nf; ++t)
            for (int e = 0; e < 3; ++e) {
                const int64_t a = F[3 * t + e], b = F[3 * t + (e + 1) % 3];
                if (a < 0 || b < 0 || a >= nv || b >= nv) {
                    bad = true;
                    return;
                }
                const int64_t u = std::min(a, b);
                if (u >= lo && u < hi) ++start[size_t(u) + 1];
            }
    });
    if (bad) return -1;
    for (size_t v = 1; v < start.size(); ++v) start[v] += start[v - 1];
    // the larger vertex x 2, + 1 when traversed backwards; row u at [start[u], start[u + 1])
    std::vector<Idx> col(size_t(3 * nf));
    struct Part {
        int64_t edges = 0, many = 0, bad = 0;
        std::vector<int64_t> once;  // u, v pairs
    };
    std::vector<Part> parts(static_cast<size_t>(nth));
    in_parts(nth, nv, [&](int k, int64_t lo, int64_t hi) {
        std::vector<Idx> fill(start.begin() + lo, start.begin() + hi);
        for (int64_t t = 0; t < nf; ++t)
            for (int e = 0; e < 3; ++e) {
                const int64_t a = F[3 * t + e], b = F[3 * t + (e + 1) % 3];
                const int64_t u = std::min(a, b);
                if (u >= lo && u < hi) col[size_t(fill[size_t(u - lo)]++)] = Idx(std::max(a, b) * 2 + (a > b ? 1 : 0));
            }
        Part& pt = parts[size_t(k)];
        for (int64_t u = lo; u < hi; ++u) {
            Idx* r0 = col.data() + start[size_t(u)];
            Idx* r1 = col.data() + start[size_t(u) + 1];
            std::sort(r0, r1);
            for (Idx* r = r0; r < r1;) {
                const Idx w = *r >> 1;
                int64_t c = 0, back = 0;
                for (; r < r1 && (*r >> 1) == w; ++r) {
                    ++c;
                    back += int64_t(*r & 1);
                }
                ++pt.edges;
                if (c == 1) {
                    pt.once.push_back(u);
                    pt.once.push_back(int64_t(w));
                }
                if (c > 2) ++pt.many;
                pt.bad += (c - back > 1 ? 1 : 0) + (back > 1 ? 1 : 0);
            }
        }
    });
    for (int k = 0; k < 4; ++k) stats[k] = 0;
    for (const Part& pt : parts) {
        for (size_t i = 0; i < pt.once.size(); i += 2) {
            if (stats[1] < cap) {
                once[2 * stats[1]] = pt.once[i];
                once[2 * stats[1] + 1] = pt.once[i + 1];
            }
            ++stats[1];
        }
        stats[0] += pt.edges;
        stats[2] += pt.many;
        stats[3] += pt.bad;
    }
    return 0;
}

}  // namespace

extern "C" {

// The number of crossing pairs of triangles F (nf,3) over vertices V (.,3) with patches patch (nf,)
// (cityseam.stitch.self_intersections); cell: the grid's cell (m), eps: the box tolerance. Up to
// 2^32 triangles and patches below 2^29 (the callers check).
int64_t csm_self_intersections(int64_t nf, const double* V, const int64_t* F, const int64_t* patch, double cell,
                               double eps, int threads) {
    if (nf <= 0) return 0;
    Checker ch(V, nf, F, patch);
    const std::vector<uint32_t> tris = ch.kept(cell, eps, threads);
    return ch.count(tris, cell, eps, threads);
}

// the grid z (ny, nx) at the local point (x, y), bilinear between cell centres, with the same
// clamping and the same arithmetic (order of operations) as cityseam.terrain.Ground.sample
struct Grid {
    int64_t ny, nx;
    const double* z;
    double x0, y0, dx, dy;

    double at(double x, double y) const {
        const int64_t imax = std::max<int64_t>(nx - 2, 0), jmax = std::max<int64_t>(ny - 2, 0);
        const int64_t di = nx > 1 ? 1 : 0, dj = ny > 1 ? nx : 0;
        const double fx = std::min(std::max((x - x0) / dx, 0.0), double(nx) - 1.0);
        const double fy = std::min(std::max((y - y0) / dy, 0.0), double(ny) - 1.0);
        const int64_t i0 = std::min(int64_t(std::floor(fx)), imax), j0 = std::min(int64_t(std::floor(fy)), jmax);
        const double tx = fx - double(i0), ty = fy - double(j0);
        const double sx = 1 - tx, sy = 1 - ty;
        const int64_t k = j0 * nx + i0;
        return sx * sy * z[k] + tx * sy * z[k + di] + sx * ty * z[k + dj] + tx * ty * z[k + dj + di];
    }
};

// out (n,3) = o[d] + uv[:,0] u[d] + uv[:,1] v[d]: the n points uv (n,2) of planar faces d (n,) (rows
// of the face tables o, u, v (., 3)) in 3D, with the arithmetic of cityseam.stitch._lift's numpy
// (the same bits)
void csm_lift(int64_t n, const double* uv, const int64_t* d, const double* o, const double* u, const double* v,
              double* out) {
    for (int64_t i = 0; i < n; ++i) {
        const int64_t f = 3 * d[i];
        const double a = uv[2 * i], b = uv[2 * i + 1];
        for (int k = 0; k < 3; ++k) out[3 * i + k] = o[f + k] + a * u[f + k] + b * v[f + k];
    }
}

// out (n,2) = the points X[g] (.,3) of the faces d (n,) in their planes: ((p - o[d]) . u[d],
// (p - o[d]) . v[d]), each dot product summed left to right without fused multiply-adds (what
// OpenBLAS' ddot does for 3 elements here: cityseam.geometry.row_dots' bits on this machine); a
// point with d < 0 keeps its x, y (the terrain)
void csm_project(int64_t n, const double* X, const int64_t* g, const int64_t* d, const double* o, const double* u,
                 const double* v, double* out, int threads) {
    auto part = [&](int64_t lo, int64_t hi) {
        for (int64_t i = lo; i < hi; ++i) {
            const double* p = X + 3 * g[i];
            if (d[i] < 0) {
                out[2 * i] = p[0];
                out[2 * i + 1] = p[1];
                continue;
            }
            const int64_t f = 3 * d[i];
            const double q0 = p[0] - o[f], q1 = p[1] - o[f + 1], q2 = p[2] - o[f + 2];
            out[2 * i] = (q0 * u[f] + q1 * u[f + 1]) + q2 * u[f + 2];
            out[2 * i + 1] = (q0 * v[f] + q1 * v[f + 1]) + q2 * v[f + 2];
        }
    };
    in_chunks(n, threads, part);
}

// The points g (m,) of n_dom domains, domain d's at [g_off[d], g_off[d + 1]), numbered within
// their domain by first appearance: local (m,) their numbers, ids (<= m) each domain's distinct
// points in that order, domain after domain, ids_off (n_dom + 1) where each domain's begin there.
// g in [0, n_points). Returns the number of ids, or -1 when a point is out of range.
int64_t csm_first_ids(int64_t n_dom, const int64_t* g_off, const int64_t* g, int64_t n_points, int64_t* local,
                      int64_t* ids, int64_t* ids_off) {
    std::vector<int64_t> at(static_cast<size_t>(n_points), -1);  // a point's number in the current domain
    int64_t k = 0;
    ids_off[0] = 0;
    for (int64_t d = 0; d < n_dom; ++d) {
        const int64_t begin = k;
        for (int64_t i = g_off[d]; i < g_off[d + 1]; ++i) {
            const int64_t p = g[i];
            if (p < 0 || p >= n_points) return -1;
            int64_t& a = at[size_t(p)];
            if (a < begin) {  // not yet seen in this domain (numbers of earlier domains are lower)
                a = k;
                ids[k++] = p;
            }
            local[i] = a - begin;
        }
        ids_off[d + 1] = k;
    }
    return k;
}

// out (n,) = the grid z (ny, nx) at the n local points xy (n,2) (Grid::at)
void csm_bilinear(int64_t ny, int64_t nx, const double* z, double x0, double y0, double dx, double dy, int64_t n,
                  const double* xy, double* out) {
    const Grid g{ny, nx, z, x0, y0, dx, dy};
    for (int64_t p = 0; p < n; ++p) out[p] = g.at(xy[2 * p], xy[2 * p + 1]);
}

// dev (4 nf,) = |ground - plane| at the centroid (block 0) and the edge midpoints p0p1, p1p2, p2p0
// (blocks 1-3) of each triangle F (nf,3) over V (.,3), the ground being the grid z (ny, nx) as in
// csm_bilinear; the points with the arithmetic of cityseam.stitch.terrain_fit (the same bits)
void csm_terrain_dev(int64_t nf, const double* V, const int64_t* F, int64_t ny, int64_t nx, const double* z,
                     double x0, double y0, double dx, double dy, double* dev, int threads) {
    const Grid g{ny, nx, z, x0, y0, dx, dy};
    auto part = [&](int64_t t0, int64_t t1) {
        for (int64_t t = t0; t < t1; ++t) {
            const double* a = V + 3 * F[3 * t];
            const double* b = V + 3 * F[3 * t + 1];
            const double* c = V + 3 * F[3 * t + 2];
            double p[4][3];
            for (int k = 0; k < 3; ++k) {
                p[0][k] = (a[k] + b[k] + c[k]) / 3;
                p[1][k] = (a[k] + b[k]) / 2;
                p[2][k] = (b[k] + c[k]) / 2;
                p[3][k] = (c[k] + a[k]) / 2;
            }
            for (int q = 0; q < 4; ++q) dev[q * nf + t] = std::abs(g.at(p[q][0], p[q][1]) - p[q][2]);
        }
    };
    in_chunks(nf, threads, part);
}

// F (m,3) = the global vertex ids of the triangles tri (m,3) of n_dom domains (tri_off (n_dom+1,):
// each domain's rows): a local index i >= 0 of domain d is gid[pt_off[d] + i], an entry -g-1 is the
// global id g (cityseam.stitch._assemble). Returns the number of local indices outside their domain.
int64_t csm_global_faces(int64_t n_dom, const int64_t* tri_off, const int64_t* pt_off, const int64_t* tri,
                         const int64_t* gid, int64_t* F, int threads) {
    const int64_t m = tri_off[n_dom];
    std::atomic<int64_t> bad(0);
    auto part = [&](int64_t lo, int64_t hi) {
        if (lo >= hi) return;
        // the domain of row lo: the last d with tri_off[d] <= lo
        int64_t d = int64_t(std::upper_bound(tri_off, tri_off + n_dom + 1, lo) - tri_off) - 1;
        int64_t nbad = 0;
        for (int64_t r = lo; r < hi; ++r) {
            while (r >= tri_off[d + 1]) ++d;
            const int64_t base = pt_off[d], n = pt_off[d + 1] - base;
            for (int k = 0; k < 3; ++k) {
                const int64_t t = tri[3 * r + k];
                if (t >= 0) {
                    if (t >= n) {
                        ++nbad;
                        F[3 * r + k] = -1;
                    } else {
                        F[3 * r + k] = gid[base + t];
                    }
                } else {
                    F[3 * r + k] = -t - 1;
                }
            }
        }
        bad += nbad;
    };
    in_chunks(m, threads, part);
    return bad.load();
}

// The edge table of triangles F (nf,3) over nv vertices (cityseam.stitch._edge_table): stats =
// (undirected edges, edges used once, edges used more than twice, directed edges used more than
// once); the edges used once, sorted (u < v, by u then v), in once (cap,2) when they fit (a caller
// with fewer than stats[1] places calls again); on up to threads threads (edge_table). Returns -1
// when a vertex index is out of range.
int64_t csm_edge_table(int64_t nf, const int64_t* F, int64_t nv, int64_t* stats, int64_t* once, int64_t cap,
                       int threads) {
    for (int k = 0; k < 4; ++k) stats[k] = 0;
    if (nf <= 0 || nv <= 0) return 0;
    // 32-bit rows and columns when they fit: half the memory traffic
    if (3 * nf < (int64_t(1) << 32) && nv < (int64_t(1) << 31))
        return edge_table<uint32_t>(nf, F, nv, stats, once, cap, threads);
    return edge_table<uint64_t>(nf, F, nv, stats, once, cap, threads);
}

// area (nf,), Qt (nf,) and |n_z| (nf,) of the triangles F (nf,3) over V (.,3), with the order of
// operations of cityseam.geometry.triangle_measures (numpy), so the same bits
void csm_measures(int64_t nf, const double* V, const int64_t* F, double* area, double* qt, double* nz, int threads) {
    auto part = [&](int64_t t0, int64_t t1) {
        for (int64_t t = t0; t < t1; ++t) {
            const double* p0 = V + 3 * F[3 * t];
            const double* p1 = V + 3 * F[3 * t + 1];
            const double* p2 = V + 3 * F[3 * t + 2];
            const double ux = p1[0] - p0[0], uy = p1[1] - p0[1], uz = p1[2] - p0[2];
            const double vx = p2[0] - p0[0], vy = p2[1] - p0[1], vz = p2[2] - p0[2];
            const double cx = uy * vz - uz * vy, cy = uz * vx - ux * vz, cz = ux * vy - uy * vx;
            const double n = std::sqrt(cx * cx + cy * cy + cz * cz);
            area[t] = 0.5 * n;
            nz[t] = std::abs(cz) / std::max(n, 1e-300);
            const double ax = p1[0] - p2[0], ay = p1[1] - p2[1], az = p1[2] - p2[2];
            const double bx = p2[0] - p0[0], by = p2[1] - p0[1], bz = p2[2] - p0[2];
            const double dx = p0[0] - p1[0], dy = p0[1] - p1[1], dz = p0[2] - p1[2];
            const double a = std::sqrt(ax * ax + ay * ay + az * az);
            const double b = std::sqrt(bx * bx + by * by + bz * bz);
            const double c = std::sqrt(dx * dx + dy * dy + dz * dz);
            const double abc = a * b * c;
            double q = 0.0;
            if (abc > 0) q = std::min(std::max((b + c - a) * (c + a - b) * (a + b - c) / abc, 0.0), 1.0);
            qt[t] = q;
        }
    };
    in_chunks(nf, threads, part);
}

// flip (nf,) = 1 for the triangles of F (nf,3) over V (.,3) that face the wrong way
// (cityseam.stitch._orient): a triangle of a domain d (dom (nf,)) with up[d] != 0 (the terrain)
// when its normal points down, (x1 - x0)(y2 - y0) - (y1 - y0)(x2 - x0) < 0; any other when its
// normal (p1 - p0) x (p2 - p0) is against the domain's normal want[d] (D,3)
void csm_orient(int64_t nf, const double* V, const int64_t* F, const int64_t* dom, const uint8_t* up,
                const double* want, uint8_t* flip, int threads) {
    auto part = [&](int64_t t0, int64_t t1) {
        for (int64_t t = t0; t < t1; ++t) {
            const double* p0 = V + 3 * F[3 * t];
            const double* p1 = V + 3 * F[3 * t + 1];
            const double* p2 = V + 3 * F[3 * t + 2];
            const int64_t d = dom[t];
            if (up[d]) {
                flip[t] = (p1[0] - p0[0]) * (p2[1] - p0[1]) - (p1[1] - p0[1]) * (p2[0] - p0[0]) < 0 ? 1 : 0;
                continue;
            }
            const double ux = p1[0] - p0[0], uy = p1[1] - p0[1], uz = p1[2] - p0[2];
            const double vx = p2[0] - p0[0], vy = p2[1] - p0[1], vz = p2[2] - p0[2];
            const double cx = uy * vz - uz * vy, cy = uz * vx - ux * vz, cz = ux * vy - uy * vx;
            const double* w = want + 3 * d;
            flip[t] = cx * w[0] + cy * w[1] + cz * w[2] < 0 ? 1 : 0;
        }
    };
    in_chunks(nf, threads, part);
}

}  // extern "C"

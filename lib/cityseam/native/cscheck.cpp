// cscheck: the surface checks of cityseam.stitch that look at pairs of triangles, and the ground's
// bilinear sampler (cityseam.terrain.Ground.sample), compiled.
//
// csm_self_intersections counts the pairs of triangles of different patches that cross each other
// and share no vertex, with the same candidates and the same arithmetic as
// cityseam.stitch._self_intersections (the numpy version, kept as the fallback and as the
// reference the tests compare with):
//  - when there is terrain (patch 0) and there are buildings, a building triangle is checked only
//    where it reaches down to the highest terrain point around it (a 2D grid of cells 4 x cell,
//    dilated by one cell, marked at the four corner cells of each terrain triangle's box);
//  - candidate pairs share a cell of a uniform 3D grid (cell, m) over the triangles' boxes; a pair
//    sharing several cells is taken in the one where, along each axis, one of the two boxes
//    starts; its boxes must overlap (within eps) along every axis;
//  - a pair crosses when one of its 6 edge-triangle segment tests (Moller-Trumbore, strictly
//    inside: 1e-7 in the barycentric coordinates and along the segment) hits.
//
// csm_edge_table counts the triangles on every undirected edge (cityseam.stitch._edge_table),
// csm_measures gives each triangle's area, Qt and |n_z| with the arithmetic of
// cityseam.geometry.triangle_measures (the same bits), csm_orient finds the triangles to turn
// (cityseam.stitch._orient) and csm_terrain_dev the terrain's deviations from the ground
// (cityseam.stitch.terrain_fit, the same bits).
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

class Checker {
public:
    Checker(const double* V, int64_t nf, const int64_t* F, const int64_t* patch)
        : V_(V), F_(F), patch_(patch), nf_(nf) {
        lo_.resize(size_t(nf));
        hi_.resize(size_t(nf));
        for (int64_t t = 0; t < nf; ++t) {
            V3 l{kInf, kInf, kInf}, h{-kInf, -kInf, -kInf};
            for (int k = 0; k < 3; ++k) {
                const V3 p = vert(F[3 * t + k]);
                l = {std::min(l.x, p.x), std::min(l.y, p.y), std::min(l.z, p.z)};
                h = {std::max(h.x, p.x), std::max(h.y, p.y), std::max(h.z, p.z)};
            }
            lo_[size_t(t)] = l;
            hi_[size_t(t)] = h;
        }
    }

    // the triangles to check (stitch._near_terrain)
    std::vector<int64_t> kept(double cell, double eps) const {
        std::vector<int64_t> all;
        bool terr = false, bld = false;
        for (int64_t t = 0; t < nf_; ++t) (patch_[t] == 0 ? terr : bld) = true;
        if (!(terr && bld)) {
            for (int64_t t = 0; t < nf_; ++t) all.push_back(t);
            return all;
        }
        const double c2 = 4.0 * cell;
        double bx = kInf, by = kInf;
        for (int64_t t = 0; t < nf_; ++t) {
            bx = std::min(bx, lo_[size_t(t)].x);
            by = std::min(by, lo_[size_t(t)].y);
        }
        auto ij = [&](double v, double base) { return int64_t(std::floor((v - base) / c2)); };
        int64_t sx = 0, sy = 0;
        for (int64_t t = 0; t < nf_; ++t) {
            sx = std::max(sx, ij(hi_[size_t(t)].x, bx));
            sy = std::max(sy, ij(hi_[size_t(t)].y, by));
        }
        sx += 3;
        sy += 3;
        std::vector<double> zmax(size_t(sx * sy), -kInf), dil(size_t(sx * sy), -kInf);
        auto corners = [&](int64_t t, int64_t out[4]) {
            const int64_t i0 = std::min(ij(lo_[size_t(t)].x, bx), sx - 1), i1 = std::min(ij(hi_[size_t(t)].x, bx), sx - 1);
            const int64_t j0 = std::min(ij(lo_[size_t(t)].y, by), sy - 1), j1 = std::min(ij(hi_[size_t(t)].y, by), sy - 1);
            out[0] = i0 * sy + j0;
            out[1] = i0 * sy + j1;
            out[2] = i1 * sy + j0;
            out[3] = i1 * sy + j1;
        };
        int64_t c[4];
        for (int64_t t = 0; t < nf_; ++t) {
            if (patch_[t] != 0) continue;
            corners(t, c);
            for (int64_t k : c) zmax[size_t(k)] = std::max(zmax[size_t(k)], hi_[size_t(t)].z);
        }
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
        for (int64_t t = 0; t < nf_; ++t) {
            bool keep = patch_[t] == 0;
            if (!keep) {
                corners(t, c);
                for (int64_t k : c) keep = keep || lo_[size_t(t)].z <= dil[size_t(k)] + eps;
            }
            if (keep) all.push_back(t);
        }
        return all;
    }

    int64_t count(const std::vector<int64_t>& tris, double cell, double eps, int threads) const {
        bool any_building = false;
        for (int64_t t : tris) any_building = any_building || patch_[t] != 0;
        if (!any_building) return 0;
        // a coarser grid while the boxes would fill too many cells
        V3 base{kInf, kInf, kInf};
        for (int64_t t : tris) {
            const V3& l = lo_[size_t(t)];
            base = {std::min(base.x, l.x), std::min(base.y, l.y), std::min(base.z, l.z)};
        }
        std::vector<Entry> ent;
        for (;;) {
            int64_t n = 0;
            int64_t dx = 0, dy = 0, dz = 0;
            for (int64_t t : tris) {
                int64_t a[3], b[3];
                cells(t, base, cell, a, b);
                n += (b[0] - a[0] + 1) * (b[1] - a[1] + 1) * (b[2] - a[2] + 1);
                dx = std::max(dx, b[0] + 1);
                dy = std::max(dy, b[1] + 1);
                dz = std::max(dz, b[2] + 1);
            }
            const double n_cells = double(dx) * double(dy) * double(dz);
            if (n > std::max<int64_t>(8 * int64_t(tris.size()), 1 << 20) || n_cells > 4e18) {
                cell *= 2;
                continue;
            }
            ent.reserve(size_t(n));  // at most n (the terrain's only where a building's are)
            // the buildings' entries first; the terrain's only in cells that hold a building entry
            std::vector<int64_t> used;  // sorted cells of building entries (or marks, below)
            const bool dense = n_cells <= 6.4e7;
            std::vector<char> mark(dense ? size_t(n_cells) : 0, 0);
            for (int pass = 0; pass < 2; ++pass) {
                for (int64_t t : tris) {
                    if ((patch_[t] == 0) != (pass == 1)) continue;
                    int64_t a[3], b[3];
                    cells(t, base, cell, a, b);
                    for (int64_t i = a[0]; i <= b[0]; ++i)
                        for (int64_t j = a[1]; j <= b[1]; ++j)
                            for (int64_t k = a[2]; k <= b[2]; ++k) {
                                const int64_t c = (i * dy + j) * dz + k;
                                if (pass == 1 && !(dense ? mark[size_t(c)] != 0 : std::binary_search(used.begin(), used.end(), c)))
                                    continue;
                                const uint64_t first = uint64_t((i == a[0]) | ((j == a[1]) << 1) | ((k == a[2]) << 2));
                                ent.push_back({c, (uint64_t(patch_[t]) << 35) | (uint64_t(t) << 3) | first});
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
                            if (!overlap(ent[a].t(), ent[b].t(), eps)) continue;
                            if (crosses(ent[a].t(), ent[b].t())) ++local;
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
    // a triangle in a grid cell: key = patch << 35 | triangle << 3 | first (bit k: the cell is where
    // its box starts along axis k), so (cell, key) sorts by (cell, patch, triangle) in 16 bytes
    struct Entry {
        int64_t cell;
        uint64_t key;
        int64_t patch() const { return int64_t(key >> 35); }
        int64_t t() const { return int64_t((key >> 3) & 0xFFFFFFFFull); }
        unsigned first() const { return unsigned(key & 7); }
    };
    static constexpr double kInf = std::numeric_limits<double>::infinity();

    V3 vert(int64_t i) const { return {V_[3 * i], V_[3 * i + 1], V_[3 * i + 2]}; }

    void cells(int64_t t, const V3& base, double cell, int64_t a[3], int64_t b[3]) const {
        const V3 &l = lo_[size_t(t)], &h = hi_[size_t(t)];
        a[0] = int64_t(std::floor((l.x - base.x) / cell));
        a[1] = int64_t(std::floor((l.y - base.y) / cell));
        a[2] = int64_t(std::floor((l.z - base.z) / cell));
        b[0] = int64_t(std::floor((h.x - base.x) / cell));
        b[1] = int64_t(std::floor((h.y - base.y) / cell));
        b[2] = int64_t(std::floor((h.z - base.z) / cell));
    }

    bool overlap(int64_t a, int64_t b, double eps) const {
        const V3 &la = lo_[size_t(a)], &ha = hi_[size_t(a)], &lb = lo_[size_t(b)], &hb = hi_[size_t(b)];
        return la.x <= hb.x + eps && lb.x <= ha.x + eps && la.y <= hb.y + eps && lb.y <= ha.y + eps &&
               la.z <= hb.z + eps && lb.z <= ha.z + eps;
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
    std::vector<V3> lo_, hi_;
};

// part(t0, t1) over [0, n) in contiguous chunks of at least 50,000, one per thread (up to threads)
template <class F>
void in_chunks(int64_t n, int threads, const F& part) {
    const int nth = std::max(1, std::min<int>(threads, int(n / 50000) + 1));
    std::vector<std::thread> pool;
    for (int k = 1; k < nth; ++k) pool.emplace_back(part, n * k / nth, n * (k + 1) / nth);
    part(0, n / nth);
    for (auto& th : pool) th.join();
}

}  // namespace

extern "C" {

// The number of crossing pairs of triangles F (nf,3) over vertices V (.,3) with patches patch (nf,)
// (cityseam.stitch.self_intersections); cell: the grid's cell (m), eps: the box tolerance. Up to
// 2^32 triangles and patches below 2^29 (the callers check).
int64_t csm_self_intersections(int64_t nf, const double* V, const int64_t* F, const int64_t* patch, double cell,
                               double eps, int threads) {
    if (nf <= 0) return 0;
    const Checker ch(V, nf, F, patch);
    return ch.count(ch.kept(cell, eps), cell, eps, threads);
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
// with fewer than stats[1] places calls again). Counting sort by the smaller vertex, then a sort
// of each (short) row. Returns -1 when a vertex index is out of range.
int64_t csm_edge_table(int64_t nf, const int64_t* F, int64_t nv, int64_t* stats, int64_t* once, int64_t cap) {
    for (int k = 0; k < 4; ++k) stats[k] = 0;
    if (nf <= 0 || nv <= 0) return 0;
    std::vector<int64_t> start(size_t(nv) + 1, 0);
    for (int64_t t = 0; t < nf; ++t)
        for (int k = 0; k < 3; ++k) {
            const int64_t a = F[3 * t + k], b = F[3 * t + (k + 1) % 3];
            if (a < 0 || b < 0 || a >= nv || b >= nv) return -1;
            ++start[size_t(std::min(a, b)) + 1];
        }
    for (size_t v = 1; v < start.size(); ++v) start[v] += start[v - 1];
    std::vector<int64_t> fill(start.begin(), start.end() - 1);
    std::vector<uint64_t> col(size_t(3 * nf));  // the larger vertex x 2, + 1 when traversed backwards
    for (int64_t t = 0; t < nf; ++t)
        for (int k = 0; k < 3; ++k) {
            const int64_t a = F[3 * t + k], b = F[3 * t + (k + 1) % 3];
            col[size_t(fill[size_t(std::min(a, b))]++)] = uint64_t(std::max(a, b)) * 2 + (a > b ? 1 : 0);
        }
    int64_t n_edges = 0, n_once = 0, n_many = 0, n_bad = 0;
    for (int64_t u = 0; u < nv; ++u) {
        uint64_t* r0 = col.data() + start[size_t(u)];
        uint64_t* r1 = col.data() + start[size_t(u) + 1];
        std::sort(r0, r1);
        for (uint64_t* r = r0; r < r1;) {
            const uint64_t w = *r >> 1;
            int64_t c = 0, back = 0;
            for (; r < r1 && (*r >> 1) == w; ++r) {
                ++c;
                back += int64_t(*r & 1);
            }
            ++n_edges;
            if (c == 1) {
                if (n_once < cap) {
                    once[2 * n_once] = u;
                    once[2 * n_once + 1] = int64_t(w);
                }
                ++n_once;
            }
            if (c > 2) ++n_many;
            n_bad += (c - back > 1 ? 1 : 0) + (back > 1 ? 1 : 0);
        }
    }
    stats[0] = n_edges;
    stats[1] = n_once;
    stats[2] = n_many;
    stats[3] = n_bad;
    return 0;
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

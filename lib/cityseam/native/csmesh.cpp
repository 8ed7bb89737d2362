// csmesh: the compiled core of cityseam.mesh2d.tri2d -- graded quality meshing of many 2D domains whose
// boundary points and segments are kept exactly.
//
// Per domain (domains run on a few threads, each on its own):
//  1. a constrained Delaunay triangulation (the CDT library, MPL-2.0, vendored in cdt/) of the
//     boundary points and segments plus graded quadtree seed points (those outside the domain
//     dropped first by an even-odd test, each moved by a deterministic 1e-3 of its cell so no four
//     are exactly cocircular); the triangles of odd depth (even-odd rule over the loops) are the
//     domain. A small domain (at most kOwnPoints points and seeds: every building face) is first
//     triangulated without the library, by Bowyer-Watson insertion (initial_own); when all its
//     segments are edges of that Delaunay triangulation it is the constrained one (nearly every
//     building face; the library's per-domain set-up costs more than such a small triangulation);
//  2. incremental Delaunay refinement (Bowyer-Watson, the cavity never crosses a boundary segment):
//     the worst-sized triangle first; a triangle is bad when its circumradius R > 0.85 h, or its
//     quality Qt < 0.6 while R > 0.35 h (h: the mean size at its corners). It proposes its
//     off-centre; a proposal across a boundary segment, or seeing one under more than ~80 degrees,
//     is replaced by that segment's frontal point (the apex of the equilateral triangle on it).
//     Boundary segments are never split. A point closer than 0.45 h to an existing one is not
//     inserted;
//  3. density-weighted ODT smoothing of the inner points (each moves to the weighted mean of its
//     triangles' circumcentres, weights area / h^2, at most a third of its shortest edge, never
//     folding a triangle or encroaching a segment), Lawson flips restoring the constrained
//     Delaunay property after each pass; the third pass on only the points whose triangles were
//     not all of Qt >= kSkipQ in the second;
//  4. a polish of what is still poor: an inner corner of a triangle with Qt < 0.5 moves towards the
//     mean of its neighbours where that raises the worst quality of its triangles (flips from the
//     moved points' triangles after each pass).
// A large domain (> kParallelPoints inner points) finds its seeds, smooths and flips in two halves
// on two threads; its output does not depend on the number of threads. Its inner points and
// triangles are renumbered along a Hilbert curve before and after the refinement, so the later
// passes over them stay in the cache (the refinement appends its points in queue order, scattered).
// The size field is h(p) = min(domain max, min_i(h_i + grading |p - p_i|)) over the domain's
// boundary points p_i with sizes h_i, evaluated exactly with a branch-and-bound k-d tree.
//
// C interface (ctypes, see cityseam/native/__init__.py): csm_mesh -> handle, csm_count, csm_fetch, csm_free.
#include "cdt/CDT.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <exception>
#include <limits>
#include <memory>
#include <queue>
#include <string>
#include <thread>
#include <vector>

namespace {

constexpr double kRSize = 0.85;        // refine when R > kRSize * h
constexpr double kRQual = 0.35;        // quality refinement only while R > kRQual * h
constexpr double kQRefine = 0.6;       // quality below which a triangle is refined
constexpr double kEncroachCos = 0.17;  // a point sees a segment under more than ~80 degrees
constexpr double kThin = 0.45;         // no point closer than kThin * h to an existing one
// a quadtree cell of side s splits while h < kSeedCell * s at its centre: the seeds (one per leaf)
// are 0.67-1.33 h apart, and the inner edges come out close to h long after smoothing (a larger
// factor makes them shorter than the boundary's pieces, with more triangles and no better quality)
constexpr double kSeedCell = 0.75;
constexpr double kInf = std::numeric_limits<double>::infinity();
// from the third smoothing pass on, a point whose triangles were all of Qt >= kSkipQ when the pass
// before visited it stays (most points do; the mean Qt stays within a few thousandths of three
// full passes', closer than with two passes: bench/README.md)
constexpr double kSkipQ = 0.8;
constexpr size_t kParallelPoints = 20000;  // a domain with more inner points smooths its two halves in parallel
constexpr size_t kOwnPoints = 4096;  // a domain with at most this many points + seeds is triangulated without the CDT library

struct Pt {
    double x, y;
};

// the adaptive predicates' first, floating-point stage inline (the same operations and error
// bounds as predicates.h, so the same values): only when it cannot decide is the library's
// exact evaluation called
constexpr double kEps = 0x1p-53;
constexpr double kCcwBoundA = (3.0 + 16.0 * kEps) * kEps;
constexpr double kIccBoundA = (10.0 + 96.0 * kEps) * kEps;

inline double orient(const Pt& a, const Pt& b, const Pt& c) {  // > 0: c left of a->b
    const double acx = a.x - c.x, bcx = b.x - c.x, acy = a.y - c.y, bcy = b.y - c.y;
    const double detleft = acx * bcy, detright = acy * bcx, det = detleft - detright;
    if ((detleft < 0) != (detright < 0) || detleft == 0 || detright == 0) return det;
    if (std::abs(det) >= std::abs(kCcwBoundA * std::abs(detleft + detright))) return det;
    return predicates::orient2d(a.x, a.y, b.x, b.y, c.x, c.y);
}
inline double incircle(const Pt& a, const Pt& b, const Pt& c, const Pt& d) {  // > 0: d inside
    const double adx = a.x - d.x, bdx = b.x - d.x, cdx = c.x - d.x;
    const double ady = a.y - d.y, bdy = b.y - d.y, cdy = c.y - d.y;
    const double bdxcdy = bdx * cdy, cdxbdy = cdx * bdy, cdxady = cdx * ady;
    const double adxcdy = adx * cdy, adxbdy = adx * bdy, bdxady = bdx * ady;
    const double alift = adx * adx + ady * ady, blift = bdx * bdx + bdy * bdy, clift = cdx * cdx + cdy * cdy;
    const double det = alift * (bdxcdy - cdxbdy) + blift * (cdxady - adxcdy) + clift * (adxbdy - bdxady);
    const double permanent = (std::abs(bdxcdy) + std::abs(cdxbdy)) * alift + (std::abs(cdxady) + std::abs(adxcdy)) * blift +
                             (std::abs(adxbdy) + std::abs(bdxady)) * clift;
    if (std::abs(det) >= std::abs(kIccBoundA * permanent)) return det;
    return predicates::incircle(a.x, a.y, b.x, b.y, c.x, c.y, d.x, d.y);
}
inline double norm(double x, double y) { return std::sqrt(x * x + y * y); }
inline double dist(const Pt& a, const Pt& b) { return norm(a.x - b.x, a.y - b.y); }

// ----------------------------------------------------------------------------------------------
// k-d tree over weighted points (2D: Pt, 3D: P3): min_i(h_i + g |p - p_i|) by branch and bound

struct P3 {
    double x, y, z;
};
inline double coord(const Pt& p, int axis) { return axis == 0 ? p.x : p.y; }
inline double coord(const P3& p, int axis) { return axis == 0 ? p.x : axis == 1 ? p.y : p.z; }
inline double dist2(const Pt& a, const Pt& b) { return (a.x - b.x) * (a.x - b.x) + (a.y - b.y) * (a.y - b.y); }
inline double dist2(const P3& a, const P3& b) {
    return (a.x - b.x) * (a.x - b.x) + (a.y - b.y) * (a.y - b.y) + (a.z - b.z) * (a.z - b.z);
}
inline double dist(const P3& a, const P3& b) {
    return std::sqrt((a.x - b.x) * (a.x - b.x) + (a.y - b.y) * (a.y - b.y) + (a.z - b.z) * (a.z - b.z));
}

template <class P, int D>
class WeightedTree {
public:
    // the points and weights are only needed in tree order (lp_, lh_) once the tree is built; a
    // large tree builds its two halves on two threads (the same tree, its nodes in another order)
    WeightedTree(std::vector<P> p, std::vector<double> h, int threads = 1) {
        std::vector<int> idx(p.size());
        for (size_t i = 0; i < idx.size(); ++i) idx[i] = int(i);
        if (!idx.empty()) build(p, h, idx, 0, int(idx.size()), nodes_, threads);
        lp_.reserve(idx.size());
        lh_.reserve(idx.size());
        for (int i : idx) {
            lp_.push_back(p[size_t(i)]);
            lh_.push_back(h[size_t(i)]);
        }
    }

    // min(best, min_i(h_i + g |q - p_i|)); with_h false: the plain nearest distance (h_i = 0, g = 1);
    // any: return the first value found below best (enough to decide whether the minimum is)
    double query(const P& q, double g, double best, bool with_h, bool any = false) const {
        if (nodes_.empty()) return best;
        // the stack holds each node with its lower bound, computed once when it is pushed
        int stack[128];
        double low[128];
        int top = 0;
        stack[top] = 0;
        low[top++] = bound(nodes_[0], q, g, with_h);
        while (top) {
            --top;
            if (low[top] >= best) continue;
            const Node& n = nodes_[size_t(stack[top])];
            if (n.left < 0) {
                // the leaf's points are stored in tree order (lp_, lh_); a point farther than
                // (best - h) / g by a margin far above rounding cannot lower best (no square root
                // needed), the others are computed exactly: the result is the same
                for (int k = n.begin; k < n.end; ++k) {
                    const double h = with_h ? lh_[size_t(k)] : 0.0;
                    if (h >= best) continue;
                    const double r = (best - h) / g;
                    if (best - h > 1e-6 * best && dist2(q, lp_[size_t(k)]) > r * r * (1.0 + 1e-6)) continue;
                    const double v = h + g * dist(q, lp_[size_t(k)]);
                    if (v < best) {
                        if (any) return v;
                        best = v;
                    }
                }
                continue;
            }
            // the child with the smaller bound last (popped first); children past the bound skipped
            const double la = bound(nodes_[size_t(n.left)], q, g, with_h);
            const double lr = bound(nodes_[size_t(n.right)], q, g, with_h);
            if (top + 2 > 128) continue;  // cannot happen for balanced trees of < 2^60 points
            const bool left_first = la < lr;
            const int first = left_first ? n.left : n.right, second = left_first ? n.right : n.left;
            const double lf = left_first ? la : lr, ls = left_first ? lr : la;
            if (ls < best) {
                stack[top] = second;
                low[top++] = ls;
            }
            if (lf < best) {
                stack[top] = first;
                low[top++] = lf;
            }
        }
        return best;
    }

private:
    struct Node {
        double lo[D], hi[D];
        double hmin;
        int begin, end, left, right;
    };

    static double bound(const Node& n, const P& q, double g, bool with_h) {
        double d2 = 0.0;
        for (int a = 0; a < D; ++a) {
            const double c = coord(q, a);
            const double d = std::max({n.lo[a] - c, 0.0, c - n.hi[a]});
            d2 += d * d;
        }
        return (with_h ? n.hmin : 0.0) + g * std::sqrt(d2);
    }

    static int build(const std::vector<P>& p, const std::vector<double>& h, std::vector<int>& idx, int begin, int end,
                     std::vector<Node>& nodes, int threads) {
        const int id = int(nodes.size());
        nodes.push_back(Node{});
        Node n;
        for (int a = 0; a < D; ++a) {
            n.lo[a] = kInf;
            n.hi[a] = -kInf;
        }
        n.hmin = kInf;
        n.begin = begin;
        n.end = end;
        n.left = n.right = -1;
        for (int k = begin; k < end; ++k) {
            const size_t i = size_t(idx[size_t(k)]);
            for (int a = 0; a < D; ++a) {
                n.lo[a] = std::min(n.lo[a], coord(p[i], a));
                n.hi[a] = std::max(n.hi[a], coord(p[i], a));
            }
            n.hmin = std::min(n.hmin, h[i]);
        }
        if (end - begin > 8) {
            int axis = 0;
            for (int a = 1; a < D; ++a)
                if (n.hi[a] - n.lo[a] > n.hi[axis] - n.lo[axis]) axis = a;
            const int mid = (begin + end) / 2;
            std::nth_element(idx.begin() + begin, idx.begin() + mid, idx.begin() + end,
                             [&](int u, int v) { return coord(p[size_t(u)], axis) < coord(p[size_t(v)], axis); });
            if (threads > 1 && end - begin > 100000) {
                std::vector<Node> right;  // the right half's nodes, appended after the left half's
                std::thread other([&] { build(p, h, idx, mid, end, right, threads / 2); });
                n.left = build(p, h, idx, begin, mid, nodes, threads - threads / 2);
                other.join();
                const int off = int(nodes.size());
                for (Node& m : right)
                    if (m.left >= 0) {
                        m.left += off;
                        m.right += off;
                    }
                n.right = off;
                nodes.insert(nodes.end(), right.begin(), right.end());
            } else {
                n.left = build(p, h, idx, begin, mid, nodes, 1);
                n.right = build(p, h, idx, mid, end, nodes, 1);
            }
        }
        nodes[size_t(id)] = n;
        return id;
    }

    std::vector<P> lp_;
    std::vector<double> lh_;
    std::vector<Node> nodes_;
};

using SizeTree = WeightedTree<Pt, 2>;
using SizeTree3 = WeightedTree<P3, 3>;

// ----------------------------------------------------------------------------------------------
// uniform grid of the boundary segments' encroachment lenses (each within 0.6 L of its midpoint)

class LensGrid {
public:
    LensGrid(const std::vector<Pt>& a, const std::vector<Pt>& b) : a_(a), b_(b) {
        const size_t n = a.size();
        lo_ = {kInf, kInf};
        Pt hi{-kInf, -kInf};
        double total = 0.0;
        for (size_t s = 0; s < n; ++s) {
            const Pt m{0.5 * (a[s].x + b[s].x), 0.5 * (a[s].y + b[s].y)};
            const double r = 0.6 * dist(a[s], b[s]);
            lo_.x = std::min(lo_.x, m.x - r);
            lo_.y = std::min(lo_.y, m.y - r);
            hi.x = std::max(hi.x, m.x + r);
            hi.y = std::max(hi.y, m.y + r);
            total += dist(a[s], b[s]);
        }
        if (!n) return;
        const double w = std::max(hi.x - lo_.x, 1e-9), hgt = std::max(hi.y - lo_.y, 1e-9);
        cs_ = std::max({std::sqrt(w * hgt / double(n)), total / double(n), 1e-9});
        nx_ = std::max(1, std::min(4096, int(std::ceil(w / cs_))));
        ny_ = std::max(1, std::min(4096, int(std::ceil(hgt / cs_))));
        cs_ = std::max(w / nx_, hgt / ny_);
        std::vector<int> count(size_t(nx_) * ny_ + 1, 0);
        auto range = [&](size_t s, int& i0, int& i1, int& j0, int& j1) {
            const Pt m{0.5 * (a[s].x + b[s].x), 0.5 * (a[s].y + b[s].y)};
            const double r = 0.6 * dist(a[s], b[s]);
            i0 = cell(m.x - r, lo_.x, nx_);
            i1 = cell(m.x + r, lo_.x, nx_);
            j0 = cell(m.y - r, lo_.y, ny_);
            j1 = cell(m.y + r, lo_.y, ny_);
        };
        for (size_t s = 0; s < n; ++s) {
            int i0, i1, j0, j1;
            range(s, i0, i1, j0, j1);
            for (int j = j0; j <= j1; ++j)
                for (int i = i0; i <= i1; ++i) ++count[size_t(j) * nx_ + i + 1];
        }
        for (size_t c = 1; c < count.size(); ++c) count[c] += count[c - 1];
        start_ = count;
        items_.resize(size_t(count.back()));
        for (size_t s = 0; s < n; ++s) {
            int i0, i1, j0, j1;
            range(s, i0, i1, j0, j1);
            for (int j = j0; j <= j1; ++j)
                for (int i = i0; i <= i1; ++i) items_[size_t(count[size_t(j) * nx_ + i]++)] = int(s);
        }
    }

    // the segment (other than skip) that p encroaches, the one with the nearest midpoint; -1: none
    int encroached(const Pt& p, int skip = -1) const {
        if (!nx_) return -1;
        const double fx = (p.x - lo_.x) / cs_, fy = (p.y - lo_.y) / cs_;
        if (fx < 0 || fy < 0 || fx >= nx_ || fy >= ny_) return -1;
        const size_t c = size_t(int(fy)) * nx_ + size_t(int(fx));
        int found = -1;
        double best = kInf;
        for (int k = start_[c]; k < start_[c + 1]; ++k) {
            const int s = items_[size_t(k)];
            if (s == skip || !encroaches(p, s)) continue;
            const double d = norm(0.5 * (a_[s].x + b_[s].x) - p.x, 0.5 * (a_[s].y + b_[s].y) - p.y);
            if (d < best) {
                best = d;
                found = s;
            }
        }
        return found;
    }

    bool encroaches(const Pt& p, int s) const {
        const double ax = a_[s].x - p.x, ay = a_[s].y - p.y, bx = b_[s].x - p.x, by = b_[s].y - p.y;
        return ax * bx + ay * by < kEncroachCos * norm(ax, ay) * norm(bx, by);
    }

private:
    int cell(double v, double lo, int n) const {
        return std::max(0, std::min(n - 1, int(std::floor((v - lo) / cs_))));
    }

    const std::vector<Pt>& a_;
    const std::vector<Pt>& b_;
    Pt lo_{0, 0};
    double cs_ = 1.0;
    int nx_ = 0, ny_ = 0;
    std::vector<int> start_, items_;
};

// ----------------------------------------------------------------------------------------------
// the even-odd rule over the boundary segments: a point is in the domain (where the CDT's depth is
// odd) when a path to it from outside crosses an odd number of segments. A uniform grid keeps the
// segments meeting each cell and the parity of each cell's centre (from the crossings of the
// horizontal line through the centres of its row, left of it); a point's parity is its cell
// centre's, toggled by each of the cell's segments the line from the centre to it crosses. Plain
// floating point: a point (or a cell centre) within a rounding error of a segment may be taken
// either side, which is harmless here (a seed kept in a hole is dropped by the CDT's depths, one
// dropped in the domain is made up for by the refinement)
class Parity {
public:
    Parity(const std::vector<Pt>& a, const std::vector<Pt>& b) : a_(a), b_(b) {
        const size_t n = a.size();
        if (!n) return;
        Pt hi{-kInf, -kInf};
        for (size_t s = 0; s < n; ++s) {
            lo_.x = std::min({lo_.x, a[s].x, b[s].x});
            lo_.y = std::min({lo_.y, a[s].y, b[s].y});
            hi.x = std::max({hi.x, a[s].x, b[s].x});
            hi.y = std::max({hi.y, a[s].y, b[s].y});
        }
        const double w = std::max(hi.x - lo_.x, 1e-9), hgt = std::max(hi.y - lo_.y, 1e-9);
        cs_ = std::max(std::sqrt(w * hgt / double(n)), 1e-9);
        nx_ = std::max(1, std::min(4096, int(std::ceil(w / cs_))));
        ny_ = std::max(1, std::min(4096, int(std::ceil(hgt / cs_))));
        cs_ = std::max(w / nx_, hgt / ny_) * (1.0 + 1e-12);
        std::vector<int> count(size_t(nx_) * ny_ + 1, 0);
        for (int pass = 0; pass < 2; ++pass) {
            for (size_t s = 0; s < n; ++s) {
                const int i0 = col(std::min(a[s].x, b[s].x)), i1 = col(std::max(a[s].x, b[s].x));
                const int j0 = row(std::min(a[s].y, b[s].y)), j1 = row(std::max(a[s].y, b[s].y));
                for (int j = j0; j <= j1; ++j)
                    for (int i = i0; i <= i1; ++i) {
                        const size_t c = size_t(j) * nx_ + i;
                        if (pass == 0)
                            ++count[c + 1];
                        else
                            items_[size_t(count[c]++)] = int(s);
                    }
            }
            if (pass == 0) {
                for (size_t c = 1; c < count.size(); ++c) count[c] += count[c - 1];
                start_ = count;
                items_.resize(size_t(count.back()));
            }
        }
        // the centres' parities, row by row: the crossings of the centre line, each in its cell
        odd_.assign(size_t(nx_) * ny_, 0);
        std::vector<int> per(static_cast<size_t>(nx_));
        for (int j = 0; j < ny_; ++j) {
            const double y = lo_.y + (j + 0.5) * cs_;
            std::fill(per.begin(), per.end(), 0);
            for (int i = 0; i < nx_; ++i) {
                const size_t c = size_t(j) * nx_ + i;
                const double cx = lo_.x + (i + 0.5) * cs_;
                for (int k = start_[c]; k < start_[c + 1]; ++k) {
                    const Pt &p = a_[size_t(items_[size_t(k)])], &q = b_[size_t(items_[size_t(k)])];
                    if ((p.y > y) == (q.y > y)) continue;
                    const double x = p.x + (y - p.y) * (q.x - p.x) / (q.y - p.y);
                    if (col(x) != i) continue;  // counted in the cell it crosses in
                    ++per[size_t(i)];
                    if (x < cx) odd_[c] ^= 1;
                }
            }
            int left = 0;  // crossings in the cells to the left
            for (int i = 0; i < nx_; ++i) {
                odd_[size_t(j) * nx_ + i] ^= char(left & 1);
                left += per[size_t(i)];
            }
        }
    }

    bool inside(const Pt& p) const {
        if (!nx_) return false;
        const double fx = (p.x - lo_.x) / cs_, fy = (p.y - lo_.y) / cs_;
        if (!(fx >= 0 && fy >= 0 && fx < nx_ && fy < ny_)) return false;
        const int i = int(fx), j = int(fy);
        const size_t c = size_t(j) * nx_ + i;
        const Pt m{lo_.x + (i + 0.5) * cs_, lo_.y + (j + 0.5) * cs_};
        bool odd = odd_[c] != 0;
        for (int k = start_[c]; k < start_[c + 1]; ++k) {
            const Pt &a = a_[size_t(items_[size_t(k)])], &b = b_[size_t(items_[size_t(k)])];
            if (side(m, p, a) * side(m, p, b) < 0 && side(a, b, m) * side(a, b, p) < 0) odd = !odd;
        }
        return odd;
    }

private:
    static double side(const Pt& a, const Pt& b, const Pt& c) {
        const double v = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
        return v > 0 ? 1.0 : (v < 0 ? -1.0 : 0.0);
    }
    int col(double x) const { return std::max(0, std::min(nx_ - 1, int(std::floor((x - lo_.x) / cs_)))); }
    int row(double y) const { return std::max(0, std::min(ny_ - 1, int(std::floor((y - lo_.y) / cs_)))); }

    const std::vector<Pt>& a_;
    const std::vector<Pt>& b_;
    Pt lo_{kInf, kInf};
    double cs_ = 1.0;
    int nx_ = 0, ny_ = 0;
    std::vector<int> start_, items_;
    std::vector<char> odd_;
};

// ----------------------------------------------------------------------------------------------
// one domain

struct DomainIn {
    const double* uv;  // (n,2)
    const double* h;   // (n,)
    int n;
    const int64_t* seg;  // (s,2) local indices, the domain on the left
    int ns;
    double hmax, grading;
    int smooth;
    int threads;  // threads a large domain may use for its parallel steps
};

struct DomainOut {
    std::vector<Pt> pts;  // the input points first, unchanged, then the inner points
    std::vector<std::array<int, 3>> tri;
    std::string error;  // non-empty: the domain failed (no output)
    int64_t inserted = 0;
};

class Mesher {
public:
    Mesher(const DomainIn& in, DomainOut& out)
        : in_(in), out_(out) {}

    void run() {
        load_boundary();
        if (in_.n < 3 || in_.ns < 3) {
            out_.pts.assign(bpts_.begin(), bpts_.end());
            return;
        }
        tree_.reset(new SizeTree(bpts_, bh_, in_.threads));  // copies: the tree owns its points
        lens_.reset(new LensGrid(sa_, sb_));
        parity_.reset(new Parity(sa_, sb_));
        initial();
        reorder();
        refine();
        reorder();
        for (int k = 0; k < in_.smooth; ++k)
            if (!smooth_once(k >= 2)) break;
        polish(3);
        emit();
    }

private:
    struct Item {
        double key;
        int t;
        uint32_t stamp;
        bool operator<(const Item& o) const { return key < o.key; }
    };

    // ---- input --------------------------------------------------------------------------------
    void load_boundary() {
        bpts_.resize(size_t(in_.n));
        bh_.resize(size_t(in_.n));
        for (int i = 0; i < in_.n; ++i) {
            bpts_[i] = {in_.uv[2 * i], in_.uv[2 * i + 1]};
            bh_[i] = in_.h[i];
        }
        sa_.resize(size_t(in_.ns));
        sb_.resize(size_t(in_.ns));
        for (int s = 0; s < in_.ns; ++s) {
            const int64_t u = in_.seg[2 * s], v = in_.seg[2 * s + 1];
            if (u < 0 || v < 0 || u >= in_.n || v >= in_.n || u == v)
                throw std::runtime_error("a boundary segment has a bad point index");
            sa_[s] = bpts_[size_t(u)];
            sb_[s] = bpts_[size_t(v)];
        }
        // the segments at each boundary point (CSR), for seg_index
        adj_start_.assign(size_t(in_.n) + 1, 0);
        for (int s = 0; s < in_.ns; ++s) {
            ++adj_start_[size_t(in_.seg[2 * s]) + 1];
            ++adj_start_[size_t(in_.seg[2 * s + 1]) + 1];
        }
        for (size_t i = 1; i < adj_start_.size(); ++i) adj_start_[i] += adj_start_[i - 1];
        adj_.resize(size_t(2 * in_.ns));
        std::vector<int> fill(adj_start_.begin(), adj_start_.end() - 1);
        for (int s = 0; s < in_.ns; ++s) {
            const int u = int(in_.seg[2 * s]), v = int(in_.seg[2 * s + 1]);
            adj_[size_t(fill[size_t(u)]++)] = {v, s};
            adj_[size_t(fill[size_t(v)]++)] = {u, s};
        }
        hmin_ = kInf;
        for (double v : bh_) hmin_ = std::min(hmin_, v);
    }

    // the boundary segment between points u and v (either way round; the last one given), or -1
    int seg_index(int u, int v) const {
        if (u < 0 || v < 0 || u >= in_.n || v >= in_.n) return -1;
        int found = -1;
        for (int k = adj_start_[size_t(u)]; k < adj_start_[size_t(u) + 1]; ++k)
            if (adj_[size_t(k)].first == v) found = std::max(found, adj_[size_t(k)].second);
        return found;
    }

    // the depth of each of nt triangles (corner(t, k): its k-th vertex, 0-2 those of the far triangle
    // around all; across(t, e): the triangle across its edge (corner e+1, corner e+2), or -1): the
    // fewest boundary segments a path from outside (a triangle at the far corners) crosses to reach
    // it, by a 0-1 breadth-first search; the same layers as the CDT library's
    // calculateTriangleDepths (no segments overlap here), without its hash sets
    template <class Corner, class Across>
    const std::vector<int>& depths(size_t nt, const Corner& corner, const Across& across) {
        std::vector<int>& depth = depth_;
        depth.assign(nt, std::numeric_limits<int>::max());
        std::vector<int>& dq = dq_;  // a deque in one array: front grows down, back up (<= 2 pushes a triangle)
        dq.assign(3 * nt + 1, 0);
        size_t front = nt, back = nt;
        for (size_t t = 0; t < nt; ++t)
            if (corner(t, 0) < 3 || corner(t, 1) < 3 || corner(t, 2) < 3) {
                depth[t] = 0;
                dq[back++] = int(t);
            }
        std::vector<char>& done = done_;
        done.assign(nt, 0);
        while (front < back) {
            const int t = dq[front++];
            if (done[size_t(t)]) continue;
            done[size_t(t)] = 1;
            for (int e = 0; e < 3; ++e) {
                const int n = across(size_t(t), e);
                if (n < 0 || done[size_t(n)]) continue;
                const int w = seg_index(corner(size_t(t), (e + 1) % 3) - 3, corner(size_t(t), (e + 2) % 3) - 3) >= 0 ? 1 : 0;
                const int d = depth[size_t(t)] + w;
                if (d >= depth[size_t(n)]) continue;
                depth[size_t(n)] = d;
                if (w) {
                    dq[back++] = n;
                } else {
                    if (front == 0) throw std::runtime_error("depth search overflow");
                    dq[--front] = n;
                }
            }
        }
        return depth;
    }

    // the domain from a triangulation of the boundary points and the seeds sp (its vertices: the
    // three far ones, then those, as depths() takes them): its triangles of odd depth, the boundary
    // points then the seeds those use (in the order of the triangles), and their neighbours (none
    // across a boundary segment or outside the domain)
    template <class Corner, class Across>
    void adopt(size_t nt, const Corner& corner, const Across& across, const std::vector<Pt>& sp,
               const std::vector<double>& seed_h) {
        const std::vector<int>& depth = depths(nt, corner, across);
        const int nb = in_.n;
        std::vector<int>& remap = remap_;
        remap.assign(size_t(nb) + sp.size(), -1);
        for (int i = 0; i < nb; ++i) remap[size_t(i)] = i;
        pts_ = bpts_;
        hp_ = bh_;
        tv_.clear();
        std::vector<int>& mine = mine_;  // triangle -> ours
        mine.assign(nt, -1);
        for (size_t t = 0; t < nt; ++t) {
            if (depth[t] % 2 != 1) continue;
            std::array<int, 3> a;
            bool ok = true;
            for (int k = 0; k < 3 && ok; ++k) {
                const int i = corner(t, k) - 3;  // the far triangle's three vertices come first
                if (i < 0) {
                    ok = false;
                    break;
                }
                if (remap[size_t(i)] < 0) {
                    remap[size_t(i)] = int(pts_.size());
                    pts_.push_back(sp[size_t(i - nb)]);
                    hp_.push_back(seed_h[size_t(i - nb)]);
                }
                a[k] = remap[size_t(i)];
            }
            if (ok) {
                mine[t] = int(tv_.size());
                tv_.push_back(a);
            }
        }
        // ours: neighbour e across (v_e+1, v_e+2), as across(); a boundary segment, or a triangle
        // outside the domain, is no neighbour
        tn_.assign(tv_.size(), {-1, -1, -1});
        for (size_t t = 0; t < nt; ++t) {
            const int m = mine[t];
            if (m < 0) continue;
            for (int e = 0; e < 3; ++e) {
                const int n = across(t, e);
                const int o = n < 0 ? -1 : mine[size_t(n)];
                if (o >= 0 && seg_index(tv_[size_t(m)][(e + 1) % 3], tv_[size_t(m)][(e + 2) % 3]) < 0)
                    tn_[size_t(m)][e] = o;
            }
        }
        link_boundary();
    }

    // h(p), given an upper bound of it (h is grading-Lipschitz: h(p) <= h(q) + grading |p - q|)
    double size(const Pt& p, double bound = kInf) const {
        return tree_->query(p, in_.grading, std::min(in_.hmax, bound), true);
    }

    // h(p) for a point in or near triangle t: its corners' sizes bound it
    double size_near(const Pt& p, int t) const {
        double b = kInf;
        for (int v : tv_[size_t(t)]) b = std::min(b, hp_[size_t(v)] + in_.grading * dist(p, pts_[size_t(v)]));
        return size(p, b * (1.0 + 1e-12));
    }

    // ---- 1. CDT of the boundary and the quadtree seeds ------------------------------------------
    std::vector<Pt> seeds(std::vector<double>& seed_h) const {
        Pt lo{kInf, kInf}, hi{-kInf, -kInf};
        for (const Pt& p : bpts_) {
            lo.x = std::min(lo.x, p.x);
            lo.y = std::min(lo.y, p.y);
            hi.x = std::max(hi.x, p.x);
            hi.y = std::max(hi.y, p.y);
        }
        const double s0 = in_.hmax;
        const int nx = std::max(1, int(std::ceil((hi.x - lo.x) / s0)));
        const int ny = std::max(1, int(std::ceil((hi.y - lo.y) / s0)));
        struct Cell {
            double x, y, s, bound, low;  // bounds of h at the centre (from the parent's)
        };
        std::vector<Cell> cells, next;
        if (double(nx) * ny > 4e7) throw std::runtime_error("domain too large for its maximum size");
        for (int j = 0; j < ny; ++j)
            for (int i = 0; i < nx; ++i) cells.push_back({lo.x + (i + 0.5) * s0, lo.y + (j + 0.5) * s0, s0, kInf, 0.0});
        std::vector<Pt> out;
        // one level at a time; a large level in chunks on several threads, whose results are joined
        // in chunk order: the same seeds in the same order as on one thread
        struct Part {
            std::vector<Cell> next;
            std::vector<Pt> out;
            std::vector<double> h;
        };
        auto visit = [&](size_t i0, size_t i1, Part& part) {
            for (size_t i = i0; i < i1; ++i) {
                const Cell& c = cells[i];
                const Pt p{c.x, c.y};
                const bool splits = c.s > 0.6 * hmin_;
                // h <= bound < kSeedCell s: the cell splits whatever h is exactly; h >= low >=
                // kSeedCell s: it is a leaf, and its exact h is only needed once the cheaper tests
                // keep it
                const bool leaf = !splits || c.low >= kSeedCell * c.s;
                const bool known = !leaf && !(splits && c.bound < kSeedCell * c.s);
                double h = leaf ? c.bound : (known ? size(p, c.bound) : c.bound);
                if (!leaf && h < kSeedCell * c.s) {
                    const double q = c.s / 4.0, d = in_.grading * q * 1.4143;
                    const double b = (h + d) * (1.0 + 1e-12);
                    const double l = ((known ? h : c.low) - d) * (1.0 - 1e-12);
                    part.next.push_back({c.x - q, c.y - q, c.s / 2, b, l});
                    part.next.push_back({c.x + q, c.y - q, c.s / 2, b, l});
                    part.next.push_back({c.x - q, c.y + q, c.s / 2, b, l});
                    part.next.push_back({c.x + q, c.y + q, c.s / 2, b, l});
                    continue;
                }
                if (!(p.x > lo.x && p.x < hi.x && p.y > lo.y && p.y < hi.y)) continue;
                if (!parity_->inside(p)) continue;  // in a hole, or outside the outer loop
                if (leaf) h = size(p, c.bound);
                if (tree_->query(p, 1.0, 0.7 * h, false, true) < 0.7 * h) continue;  // within 0.7 h of the boundary
                if (lens_->encroached(p) >= 0) continue;
                part.out.push_back(jitter(p, c.s));
                part.h.push_back(h);
            }
        };
        for (int level = 0; level < 40 && !cells.empty(); ++level) {
            const size_t nc = cells.size();
            const int nth = std::max(1, std::min<int>(in_.threads, int(nc / 4096)));
            std::vector<Part> parts(static_cast<size_t>(nth));
            std::vector<std::thread> pool;
            for (int k = 1; k < nth; ++k)
                pool.emplace_back(visit, nc * size_t(k) / size_t(nth), nc * size_t(k + 1) / size_t(nth), std::ref(parts[size_t(k)]));
            visit(0, nc / size_t(nth), parts[0]);
            for (auto& th : pool) th.join();
            next.clear();
            for (const Part& part : parts) {
                next.insert(next.end(), part.next.begin(), part.next.end());
                out.insert(out.end(), part.out.begin(), part.out.end());
                seed_h.insert(seed_h.end(), part.h.begin(), part.h.end());
            }
            cells.swap(next);
        }
        return out;
    }

    // a seed moved by a deterministic ~1e-3 of its cell size: the quadtree's cell centres form
    // square grids whose corners are exactly cocircular, for which every incircle test of the
    // CDT needs exact arithmetic; the smoothing moves the points far more anyway
    static Pt jitter(const Pt& p, double s) {
        uint64_t bx, by;
        std::memcpy(&bx, &p.x, 8);
        std::memcpy(&by, &p.y, 8);
        uint64_t k = bx * 0x9E3779B97F4A7C15ull ^ (by + 0x632BE59BD9B4E019ull + (bx << 6) + (bx >> 2));
        k ^= k >> 31;
        k *= 0xBF58476D1CE4E5B9ull;
        k ^= k >> 29;
        const double u = double(k >> 11) * 0x1.0p-53 - 0.5, v = double((k * 0x94D049BB133111EBull) >> 11) * 0x1.0p-53 - 0.5;
        return {p.x + 1e-3 * s * u, p.y + 1e-3 * s * v};
    }

    void initial() {
        std::vector<double> seed_h;
        const std::vector<Pt> sp = seeds(seed_h);
        if (in_.n + sp.size() <= kOwnPoints && initial_own(sp, seed_h)) return;
        CDT::Triangulation<double> cdt(CDT::VertexInsertionOrder::Auto, CDT::IntersectingConstraintEdges::NotAllowed,
                                       0.0);
        // all points first, then the segments: flips before the constraints exist are cheaper
        std::vector<CDT::V2d<double>> v;
        v.reserve(bpts_.size() + sp.size());
        for (const Pt& p : bpts_) v.push_back(CDT::V2d<double>(p.x, p.y));
        for (const Pt& p : sp) v.push_back(CDT::V2d<double>(p.x, p.y));
        cdt.insertVertices(v);
        std::vector<CDT::Edge> e;
        e.reserve(size_t(in_.ns));
        for (int s = 0; s < in_.ns; ++s) e.emplace_back(CDT::VertInd(in_.seg[2 * s]), CDT::VertInd(in_.seg[2 * s + 1]));
        cdt.insertEdges(e);
        if (cdt.fixedEdges.size() != size_t(in_.ns) || cdt.vertices.size() != v.size() + 3) {
            if (sp.empty()) throw std::runtime_error("a point lies on a boundary segment");
            throw std::runtime_error("a seed point fell on a boundary segment");
        }
        // its neighbour k is across (v_k, v_k+1): ours e is across (v_e+1, v_e+2)
        adopt(
            cdt.triangles.size(), [&](size_t t, int k) { return int(cdt.triangles[t].vertices[size_t(k)]); },
            [&](size_t t, int e) {
                const CDT::TriInd n = cdt.triangles[t].neighbors[size_t((e + 1) % 3)];
                return n == CDT::noNeighbor ? -1 : int(n);
            },
            sp, seed_h);
    }

    // 1b. a small domain's triangulation without the CDT library: Bowyer-Watson insertion of the
    // boundary points, then the seeds, into a triangle far around them (exact predicates; each point
    // found by a walk from the last new triangle). When every boundary segment is one of its edges,
    // this Delaunay triangulation is the constrained one (the library's, up to the diagonals chosen
    // among cocircular points), and the domain's triangles, points and neighbours are set as the
    // library path sets them. Else (a segment missing, a point twice) false: the library is used
    bool initial_own(const std::vector<Pt>& sp, const std::vector<double>& seed_h) {
        const int nb = in_.n, n = nb + int(sp.size());
        std::vector<Pt>& P = own_p_;  // 0-2: the far triangle, then the boundary points and the seeds
        P.resize(size_t(n) + 3);
        Pt lo{kInf, kInf}, hi{-kInf, -kInf};
        for (int i = 0; i < n; ++i) {
            const Pt& p = i < nb ? bpts_[size_t(i)] : sp[size_t(i - nb)];
            P[size_t(i) + 3] = p;
            lo = {std::min(lo.x, p.x), std::min(lo.y, p.y)};
            hi = {std::max(hi.x, p.x), std::max(hi.y, p.y)};
        }
        const double cx = 0.5 * (lo.x + hi.x), cy = 0.5 * (lo.y + hi.y);
        const double d = std::max({hi.x - lo.x, hi.y - lo.y, 1e-9 * (1.0 + std::abs(cx) + std::abs(cy))});
        P[0] = {cx - 30 * d, cy - 20 * d};
        P[1] = {cx + 30 * d, cy - 20 * d};
        P[2] = {cx, cy + 40 * d};
        auto& T = own_t_;
        auto& N = own_n_;  // N[t][e]: the triangle across (T[t][e+1], T[t][e+2]), -1 none
        auto& mark = own_mark_;
        T.assign(1, {0, 1, 2});
        N.assign(1, {-1, -1, -1});
        mark.assign(1, 0);
        // the boundary points coarse to fine along their loops (every top-th, then the odd
        // multiples of top/2, ...), then the seeds: points that follow each other along a straight
        // side cut through far fewer triangles' circumcircles than in loop order (smaller cavities,
        // for somewhat longer point-location walks)
        std::vector<int>& order = own_order_;
        order.clear();
        int top = 1;
        while (2 * top < nb) top *= 2;
        for (int j = 0; j < nb; j += top) order.push_back(j + 3);
        for (int step = top / 2; step >= 1; step /= 2)
            for (int j = step; j < nb; j += 2 * step) order.push_back(j + 3);
        for (int i = nb; i < n; ++i) order.push_back(i + 3);
        int last = 0;
        for (const int i : order) {
            const Pt& p = P[size_t(i)];
            int t = last;
            for (size_t step = 0;; ++step) {  // the visibility walk (it ends in a Delaunay triangulation)
                if (step > T.size() + 8) return false;
                int e = 0;
                while (e < 3 && orient(P[size_t(T[size_t(t)][(e + 1) % 3])], P[size_t(T[size_t(t)][(e + 2) % 3])], p) >= 0) ++e;
                if (e == 3) break;
                t = N[size_t(t)][e];
                if (t < 0) return false;
            }
            for (int v : T[size_t(t)])
                if (P[size_t(v)].x == p.x && P[size_t(v)].y == p.y) return false;
            if (!cavity(P, T, N, mark, t, p, std::numeric_limits<size_t>::max())) return false;
            if (fill_fan(T, N, i, [&] { mark.push_back(0); })) return false;
            last = slot_.back();
        }
        // every boundary segment an edge?
        std::vector<char>& found = own_found_;
        found.assign(size_t(in_.ns), 0);
        for (const auto& w : T)
            for (int e = 0; e < 3; ++e) {
                const int s = seg_index(w[(e + 1) % 3] - 3, w[(e + 2) % 3] - 3);
                if (s >= 0) found[size_t(s)] = 1;
            }
        for (char f : found)
            if (!f) return false;
        adopt(T.size(), [&](size_t t, int k) { return T[t][size_t(k)]; }, [&](size_t t, int e) { return N[t][size_t(e)]; },
              sp, seed_h);
        return true;
    }

    // the triangle at each boundary segment, and fresh stamps
    void link_boundary() {
        stamp_.assign(tv_.size(), 0);
        seg_tri_.assign(size_t(in_.ns), -1);
        for (size_t t = 0; t < tv_.size(); ++t)
            for (int e = 0; e < 3; ++e)
                if (tn_[t][e] < 0) note_boundary(int(t), e);
    }

    void note_boundary(int t, int e) {
        const int s = seg_index(tv_[size_t(t)][(e + 1) % 3], tv_[size_t(t)][(e + 2) % 3]);
        if (s >= 0) seg_tri_[size_t(s)] = t;
    }

    // ---- triangle measures ----------------------------------------------------------------------
    struct Geo {
        Pt cc, cen;
        double R, area, qt, h;
    };

    Geo geo(int t) const {
        const auto& v = tv_[size_t(t)];
        const Pt &a = pts_[size_t(v[0])], &b = pts_[size_t(v[1])], &c = pts_[size_t(v[2])];
        const double abx = b.x - a.x, aby = b.y - a.y, acx = c.x - a.x, acy = c.y - a.y;
        const double cross = abx * acy - aby * acx;
        const double d = std::abs(cross) > 1e-300 ? 2.0 * cross : 1e-300;
        const double b2 = abx * abx + aby * aby, c2 = acx * acx + acy * acy;
        const double ux = (acy * b2 - aby * c2) / d, uy = (abx * c2 - acx * b2) / d;
        Geo g;
        g.cc = {a.x + ux, a.y + uy};
        g.cen = {(a.x + b.x + c.x) / 3.0, (a.y + b.y + c.y) / 3.0};
        g.R = norm(ux, uy);
        g.area = 0.5 * std::abs(cross);
        const double s = 0.5 * (std::sqrt(b2) + std::sqrt(c2) + dist(b, c));
        const double r_in = g.area / std::max(s, 1e-300);
        g.qt = g.R > 0 ? 2.0 * r_in / std::max(g.R, 1e-300) : 0.0;
        g.h = (hp_[size_t(v[0])] + hp_[size_t(v[1])] + hp_[size_t(v[2])]) / 3.0;
        return g;
    }

    void consider(int t) {
        const Geo g = geo(t);
        if (g.R > kRSize * g.h || (g.qt < kQRefine && g.R > kRQual * g.h))
            queue_.push(Item{g.R / g.h, t, stamp_[size_t(t)]});
    }

    // ---- point location: the straight walk from `from` (inside t0) to p --------------------------
    // returns the triangle holding p, or -1 with (hit_t, hit_e) the boundary edge the walk crosses
    int walk(int t0, const Pt& from, const Pt& p, int& hit_t, int& hit_e) const {
        int t = t0;
        hit_t = hit_e = -1;
        for (size_t iter = 0; iter < tv_.size() + 8; ++iter) {
            const auto& v = tv_[size_t(t)];
            double o[3];
            for (int e = 0; e < 3; ++e) o[e] = orient(pts_[size_t(v[(e + 1) % 3])], pts_[size_t(v[(e + 2) % 3])], p);
            if (o[0] >= 0 && o[1] >= 0 && o[2] >= 0) return t;
            int exit = -1;
            for (int e = 0; e < 3 && exit < 0; ++e) {
                if (o[e] >= 0) continue;
                const Pt& a = pts_[size_t(v[(e + 1) % 3])];
                const Pt& b = pts_[size_t(v[(e + 2) % 3])];
                if (orient(from, p, a) <= 0 && orient(from, p, b) >= 0) exit = e;
            }
            if (exit < 0)  // rounding near a vertex: any edge p lies beyond
                for (int e = 0; e < 3 && exit < 0; ++e)
                    if (o[e] < 0) exit = e;
            const int n = tn_[size_t(t)][exit];
            if (n < 0) {
                hit_t = t;
                hit_e = exit;
                return -1;
            }
            t = n;
        }
        return -1;
    }

    // ---- Bowyer-Watson insertion ------------------------------------------------------------------
    bool insert(const Pt& p, int t0, double h) {
        if (!cavity(pts_, tv_, tn_, mark_, t0, p, 4096)) return false;
        double dmin = kInf;
        for (int t : cav_)
            for (int v : tv_[size_t(t)]) dmin = std::min(dmin, dist(pts_[size_t(v)], p));
        if (dmin < kThin * h) return false;
        // commit
        const int ip = int(pts_.size());
        pts_.push_back(p);
        hp_.push_back(h);
        ++out_.inserted;
        if (const char* broken = fill_fan(tv_, tn_, ip, [&] {
                stamp_.push_back(0);
                mark_.push_back(0);
            }))
            throw std::runtime_error(broken);
        for (size_t i = 0; i < rim_.size(); ++i) {
            ++stamp_[size_t(slot_[i])];
            if (rim_[i].n < 0) note_boundary(slot_[i], 2);
        }
        for (int t : slot_) consider(t);
        return true;
    }

    // ---- Bowyer-Watson steps on a triangulation (P, T, N; N[t][e]: the triangle across (T[t][e+1],
    // T[t][e+2]), -1 none): the refinement's (pts_, tv_, tn_) and initial_own's ---------------------
    using Tris = std::vector<std::array<int, 3>>;

    // the cavity of p from triangle t0 (which holds it): cav_, the triangles connected to t0 whose
    // circumcircle holds p; rim_, its boundary edges (a, b, the triangle outside or -1), ccw seen
    // from inside, sorted by a. False (mark left clear either way) when it has more than cap
    // triangles, p does not see every rim edge from inside (not star-shaped), or the rim is no
    // simple loop (a rim vertex starting two rim edges)
    bool cavity(const std::vector<Pt>& P, const Tris& T, const Tris& N, std::vector<char>& mark, int t0, const Pt& p,
                size_t cap) {
        cav_.assign(1, t0);
        mark[size_t(t0)] = 1;
        bool ok = true;
        for (size_t i = 0; i < cav_.size() && ok; ++i) {
            const int t = cav_[i];
            for (int e = 0; e < 3; ++e) {
                const int n = N[size_t(t)][e];
                if (n < 0 || mark[size_t(n)]) continue;
                const auto& w = T[size_t(n)];
                if (incircle(P[size_t(w[0])], P[size_t(w[1])], P[size_t(w[2])], p) > 0) {
                    mark[size_t(n)] = 1;
                    cav_.push_back(n);
                    if (cav_.size() > cap) ok = false;
                }
            }
        }
        rim_.clear();
        for (int t : cav_)
            for (int e = 0; e < 3; ++e) {
                const int n = N[size_t(t)][e];
                if (n >= 0 && mark[size_t(n)]) continue;
                rim_.push_back({T[size_t(t)][(e + 1) % 3], T[size_t(t)][(e + 2) % 3], n});
            }
        for (int t : cav_) mark[size_t(t)] = 0;
        if (!ok || rim_.size() != cav_.size() + 2) return false;
        for (const Rim& r : rim_)
            if (orient(P[size_t(r.a)], P[size_t(r.b)], p) <= 0) return false;
        std::sort(rim_.begin(), rim_.end(), [](const Rim& x, const Rim& y) { return x.a < y.a; });
        for (size_t i = 1; i < rim_.size(); ++i)
            if (rim_[i].a == rim_[i - 1].a) return false;
        return true;
    }

    // the fan of point ip over the cavity: a triangle (a, b, ip) per rim edge, in slot_ (the
    // cavity's triangles, then new ones at the ends of T and N, grow() called for each), facing
    // its rim edge's outside triangle (whose side is turned to it) and its two fan neighbours.
    // nullptr, or what is broken (cannot happen on a valid triangulation)
    template <class Grow>
    const char* fill_fan(Tris& T, Tris& N, int ip, const Grow& grow) {
        slot_.resize(rim_.size());
        for (size_t k = 0; k < rim_.size(); ++k) {
            if (k < cav_.size()) {
                slot_[k] = cav_[k];
            } else {
                slot_[k] = int(T.size());
                T.push_back({0, 0, 0});
                N.push_back({-1, -1, -1});
                grow();
            }
        }
        for (size_t k = 0; k < rim_.size(); ++k) {
            const int t = slot_[k], n = rim_[k].n;
            T[size_t(t)] = {rim_[k].a, rim_[k].b, ip};
            N[size_t(t)][2] = n;
            if (n >= 0 && !face_to(T, N, n, rim_[k].b, rim_[k].a, t)) return "broken adjacency";
        }
        for (size_t k = 0; k < rim_.size(); ++k) {  // (a, b, ip) meets (b, c, ip) across (b, ip)
            const int b = rim_[k].b;
            const auto it = std::lower_bound(rim_.begin(), rim_.end(), b, [](const Rim& x, int v) { return x.a < v; });
            if (it == rim_.end() || it->a != b) return "cavity is not a loop";
            const int j = slot_[size_t(it - rim_.begin())];
            N[size_t(slot_[k])][0] = j;
            N[size_t(j)][1] = slot_[k];
        }
        return nullptr;
    }

    // triangle n's edge a->b now faces t; false when n has no such edge
    static bool face_to(const Tris& T, Tris& N, int n, int a, int b, int t) {
        const auto& v = T[size_t(n)];
        for (int e = 0; e < 3; ++e)
            if (v[(e + 1) % 3] == a && v[(e + 2) % 3] == b) {
                N[size_t(n)][e] = t;
                return true;
            }
        return false;
    }

    void set_neighbour_by_edge(int n, int a, int b, int t) {  // n's edge a->b now faces t
        if (!face_to(tv_, tn_, n, a, b, t)) throw std::runtime_error("broken adjacency");
    }

    // the position of p along a Hilbert curve over a 2^16 x 2^16 grid from lo (1 / cell size: inv)
    static uint32_t hilbert(const Pt& p, const Pt& lo, double inv) {
        uint32_t x = uint32_t(std::min(65535.0, std::max(0.0, (p.x - lo.x) * inv)));
        uint32_t y = uint32_t(std::min(65535.0, std::max(0.0, (p.y - lo.y) * inv)));
        uint32_t d = 0;
        for (uint32_t s = 1u << 15; s > 0; s >>= 1) {
            const uint32_t rx = (x & s) ? 1 : 0, ry = (y & s) ? 1 : 0;
            d += s * s * ((3 * rx) ^ ry);
            if (ry == 0) {
                if (rx == 1) {
                    x = 65535 - x;
                    y = 65535 - y;
                }
                std::swap(x, y);
            }
        }
        return d;
    }

    // a large domain's inner points renumbered along a Hilbert curve, and its triangles in the order
    // of their last corner: the smoothing and the flips then visit them in an order that stays in
    // the cache. Radix and counting sorts (the keys are 32 bits): the same order as a stable sort
    void reorder() {
        const size_t nb = size_t(in_.n), np = pts_.size(), nt = tv_.size();
        if (np - nb < kParallelPoints) return;
        Pt lo{kInf, kInf}, hi{-kInf, -kInf};
        for (size_t v = nb; v < np; ++v) {
            const Pt& p = pts_[v];
            lo.x = std::min(lo.x, p.x);
            lo.y = std::min(lo.y, p.y);
            hi.x = std::max(hi.x, p.x);
            hi.y = std::max(hi.y, p.y);
        }
        const double inv = 65535.0 / std::max({hi.x - lo.x, hi.y - lo.y, 1e-300});
        const size_t m = np - nb;
        std::vector<uint32_t> key(m), key2(m);
        std::vector<int> ord(m), ord2(m);
        for (size_t k = 0; k < m; ++k) {
            key[k] = hilbert(pts_[nb + k], lo, inv);
            ord[k] = int(nb + k);
        }
        for (int shift = 0; shift < 32; shift += 8) {  // LSD radix sort of (key, point)
            size_t count[257] = {0};
            for (size_t k = 0; k < m; ++k) ++count[((key[k] >> shift) & 255) + 1];
            for (int b = 0; b < 256; ++b) count[b + 1] += count[b];
            for (size_t k = 0; k < m; ++k) {
                const size_t to = count[(key[k] >> shift) & 255]++;
                key2[to] = key[k];
                ord2[to] = ord[k];
            }
            key.swap(key2);
            ord.swap(ord2);
        }
        std::vector<int> nid(np);
        for (size_t v = 0; v < nb; ++v) nid[v] = int(v);
        std::vector<Pt> p2(np);
        std::vector<double> h2(np);
        std::copy(pts_.begin(), pts_.begin() + ptrdiff_t(nb), p2.begin());
        std::copy(hp_.begin(), hp_.begin() + ptrdiff_t(nb), h2.begin());
        for (size_t k = 0; k < m; ++k) {
            const size_t v = size_t(ord[k]);
            nid[v] = int(nb + k);
            p2[nb + k] = pts_[v];
            h2[nb + k] = hp_[v];
        }
        pts_.swap(p2);
        hp_.swap(h2);
        // triangles by their largest new corner index (a counting sort)
        std::vector<int> start(np + 1, 0), last(nt);
        for (size_t t = 0; t < nt; ++t) {
            const auto& v = tv_[t];
            last[t] = std::max({nid[size_t(v[0])], nid[size_t(v[1])], nid[size_t(v[2])]});
            ++start[size_t(last[t]) + 1];
        }
        for (size_t v = 0; v < np; ++v) start[v + 1] += start[v];
        std::vector<int> tid(nt);
        for (size_t t = 0; t < nt; ++t) tid[t] = start[size_t(last[t])]++;
        std::vector<std::array<int, 3>> tv2(nt), tn2(nt);
        for (size_t t = 0; t < nt; ++t) {
            const size_t k = size_t(tid[t]);
            for (int e = 0; e < 3; ++e) {
                tv2[k][e] = nid[size_t(tv_[t][e])];
                tn2[k][e] = tn_[t][e] < 0 ? -1 : tid[size_t(tn_[t][e])];
            }
        }
        tv_.swap(tv2);
        tn_.swap(tn2);
        for (int& t : seg_tri_)
            if (t >= 0) t = tid[size_t(t)];
        stamp_.assign(nt, 0);
        mark_.assign(nt, 0);
        queue_ = std::priority_queue<Item>();
    }

    // ---- 2. refinement ------------------------------------------------------------------------
    void refine() {
        mark_.assign(tv_.size(), 0);
        for (size_t t = 0; t < tv_.size(); ++t) consider(int(t));
        const double budget = 2e7;
        while (!queue_.empty()) {
            const Item it = queue_.top();
            queue_.pop();
            if (stamp_[size_t(it.t)] != it.stamp) continue;
            if (double(out_.inserted) > budget) break;
            const Geo g = geo(it.t);
            const Pt c = off_centre(it.t, g);
            int ht, he;
            const int at = walk(it.t, g.cen, c, ht, he);
            int offend = -1;
            if (at < 0) {
                if (ht < 0) continue;  // the walk failed (cannot happen on a valid mesh)
                const auto& v = tv_[size_t(ht)];
                offend = seg_index(v[(he + 1) % 3], v[(he + 2) % 3]);
                if (offend < 0) continue;
            } else {
                offend = lens_->encroached(c);
            }
            if (offend < 0) {
                insert(c, at, size_near(c, at));
                continue;
            }
            // the offending segment's frontal point, if it stays inside and encroaches no other one
            const Pt &a = sa_[size_t(offend)], &b = sb_[size_t(offend)];
            const Pt m{0.5 * (a.x + b.x), 0.5 * (a.y + b.y)};
            const Pt apex{m.x - (b.y - a.y) * 0.866, m.y + (b.x - a.x) * 0.866};
            const int st = seg_tri_[size_t(offend)];
            if (st < 0) continue;
            const Geo gs = geo(st);
            int ht2, he2;
            const int at2 = walk(st, gs.cen, apex, ht2, he2);
            if (at2 < 0 || lens_->encroached(apex, offend) >= 0) continue;
            if (insert(apex, at2, size_near(apex, at2)) && stamp_[size_t(it.t)] == it.stamp)
                queue_.push(Item{it.key, it.t, it.stamp});  // look at it again with the new point
        }
    }

    // off-centre (Ungor): the circumcentre, but beyond the longest edge no further from its midpoint
    // than the apex of the equilateral triangle on it
    Pt off_centre(int t, const Geo& g) const {
        const auto& v = tv_[size_t(t)];
        double best = -1;
        int k = 0;
        for (int e = 0; e < 3; ++e) {
            const double L = dist(pts_[size_t(v[(e + 1) % 3])], pts_[size_t(v[(e + 2) % 3])]);
            if (L > best) {
                best = L;
                k = e;
            }
        }
        const Pt& p = pts_[size_t(v[(k + 1) % 3])];
        const Pt& q = pts_[size_t(v[(k + 2) % 3])];
        const Pt m{0.5 * (p.x + q.x), 0.5 * (p.y + q.y)};
        const double dx = g.cc.x - m.x, dy = g.cc.y - m.y, dl = norm(dx, dy);
        const double lim = 0.866 * best;
        if (dl <= lim) return g.cc;
        return {m.x + dx * lim / dl, m.y + dy * lim / dl};
    }

    // the triangles at each point: items[start[v], start[v + 1]) (compressed rows, in triangle
    // order); given only, just at the points v with only[v] set (the others' rows empty)
    void vertex_triangles(std::vector<int>& start, std::vector<int>& items, const std::vector<char>* only = nullptr) const {
        const size_t np = pts_.size(), nt = tv_.size();
        start.assign(np + 1, 0);
        const auto wanted = [&](int v) { return only == nullptr || (*only)[size_t(v)]; };
        for (const auto& v : tv_)
            for (int k = 0; k < 3; ++k)
                if (wanted(v[k])) ++start[size_t(v[k]) + 1];
        for (size_t i = 1; i <= np; ++i) start[i] += start[i - 1];
        items.resize(size_t(start[np]));
        std::vector<int> fill(start.begin(), start.end() - 1);
        for (size_t t = 0; t < nt; ++t)
            for (int k = 0; k < 3; ++k)
                if (wanted(tv_[t][k])) items[size_t(fill[size_t(tv_[t][k])]++)] = int(t);
    }

    // ---- 3. smoothing ---------------------------------------------------------------------------
    // half(0) and half(1): on two threads when the domain may use them, else one after the other
    template <class F>
    void both_halves(const F& half) const {
        if (in_.threads > 1) {
            std::thread other(half, 1);
            half(0);
            other.join();
        } else {
            half(0);
            half(1);
        }
    }

    bool smooth_once(bool lazy) {
        const size_t np = pts_.size();
        const size_t nb = size_t(in_.n);
        if (np <= nb) return false;
        star_q_.resize(np, 0.0f);  // lazy: skip the points whose star was good (from the pass before)
        std::vector<int> start, items;
        vertex_triangles(start, items);
        bool moved = false;
        if (np - nb < kParallelPoints) {
            // Gauss-Seidel in point order
            for (size_t v = nb; v < np; ++v) moved = smooth_point(v, start, items, lazy) || moved;
        } else {
            // a large domain in two halves (inner points left and right of their median x) on two
            // threads, each in point order; the points with a neighbour in the other half after
            // both, in point order. No point of one half shares a triangle with the other half's
            // moving points, so the result does not depend on the number of threads
            std::vector<double> xs;
            xs.reserve(np - nb);
            for (size_t v = nb; v < np; ++v) xs.push_back(pts_[v].x);
            std::nth_element(xs.begin(), xs.begin() + ptrdiff_t(xs.size() / 2), xs.end());
            const double xm = xs[xs.size() / 2];
            std::vector<char> side(np, 2);  // 0 left, 1 right, 2 boundary point (fixed)
            for (size_t v = nb; v < np; ++v) side[v] = pts_[v].x < xm ? 0 : 1;
            std::vector<char> inter(np, 0);
            for (size_t v = nb; v < np; ++v)
                for (int k = start[v]; k < start[v + 1] && !inter[v]; ++k)
                    for (int u : tv_[size_t(items[size_t(k)])])
                        if (size_t(u) >= nb && side[size_t(u)] != side[v]) inter[v] = 1;
            bool moved_half[2] = {false, false};
            auto half = [&](int h) {
                for (size_t v = nb; v < np; ++v)
                    if (side[v] == h && !inter[v] && smooth_point(v, start, items, lazy)) moved_half[h] = true;
            };
            both_halves(half);
            moved = moved_half[0] || moved_half[1];
            for (size_t v = nb; v < np; ++v)
                if (inter[v]) moved = smooth_point(v, start, items, lazy) || moved;
        }
        if (moved) delaunay_flips();
        return moved;
    }

    // one smoothing move of inner point v (its triangles: items[start[v], start[v + 1])); true if it
    // moved. Its star's worst Qt goes to star_q_; lazy: it stays when that was >= kSkipQ
    bool smooth_point(size_t v, const std::vector<int>& start, const std::vector<int>& items, bool lazy) {
        if (start[v] == start[v + 1]) return false;
        if (lazy && star_q_[v] >= kSkipQ) return false;
        double ax = 0, ay = 0, ws = 0, e2min = kInf, qmin = kInf;
        for (int k = start[v]; k < start[v + 1]; ++k) {
            const int t = items[size_t(k)];
            const Geo g = geo(t);  // from the current positions (Gauss-Seidel: better than Jacobi here)
            const Pt tg = g.qt > 0.3 ? g.cc : g.cen;
            qmin = std::min(qmin, g.qt);
            const double w = g.area / std::max(g.h * g.h, 1e-24);
            ax += w * tg.x;
            ay += w * tg.y;
            ws += w;
            for (int e = 0; e < 3; ++e)
                if (tv_[size_t(t)][e] != int(v)) e2min = std::min(e2min, dist2(pts_[v], pts_[size_t(tv_[size_t(t)][e])]));
        }
        star_q_[v] = float(qmin);
        if (!(ws > 0)) return false;
        const double emin = std::sqrt(e2min);
        const Pt old = pts_[v];
        double mx = ax / ws - old.x, my = ay / ws - old.y;
        const double ml = norm(mx, my), lim = emin / 3.0;
        if (ml > lim) {
            mx *= lim / ml;
            my *= lim / ml;
        }
        if (ml < 1e-12 * emin) return false;
        const Pt x{old.x + mx, old.y + my};
        if (lens_->encroached(x) >= 0) return false;
        // no incident triangle folds or flattens: its area with v at x stays above 1e-3 of its area
        // now (plain arithmetic is exact enough for a margin of 1e-3: rounding is ~1e-16 of it)
        for (int k = start[v]; k < start[v + 1]; ++k) {
            const auto& w = tv_[size_t(items[size_t(k)])];
            const int e = w[0] == int(v) ? 0 : (w[1] == int(v) ? 1 : 2);
            const Pt& b = pts_[size_t(w[(e + 1) % 3])];
            const Pt& c = pts_[size_t(w[(e + 2) % 3])];
            const double bcx = c.x - b.x, bcy = c.y - b.y;
            const double a0 = bcx * (old.y - b.y) - bcy * (old.x - b.x);
            const double a1 = bcx * (x.y - b.y) - bcy * (x.x - b.x);
            if (!(a1 > 1e-3 * a0)) return false;
        }
        pts_[v] = x;
        return true;
    }

    // Qt = 2 r_in / R of triangle (a, b, c), -1 when it is not counter-clockwise: with r_in = A / s
    // and R = l0 l1 l2 / (4 A), Qt = 8 A^2 / (l0 l1 l2 s) (s: the half perimeter)
    static double quality(const Pt& a, const Pt& b, const Pt& c) {
        const double A = 0.5 * orient(a, b, c);
        if (A <= 0) return -1.0;
        const double l0 = dist(b, c), l1 = dist(c, a), l2 = dist(a, b), s = 0.5 * (l0 + l1 + l2);
        return 8.0 * A * A / (l0 * l1 * l2 * s);
    }

    // the worst quality of v's triangles with v at x (-1: one folds), given its triangles items[k0, k1)
    double star_quality(int v, const Pt& x, const std::vector<int>& items, int k0, int k1) const {
        double q = kInf;
        for (int k = k0; k < k1; ++k) {
            const auto& w = tv_[size_t(items[size_t(k)])];
            Pt p[3];
            for (int e = 0; e < 3; ++e) p[e] = w[e] == v ? x : pts_[size_t(w[e])];
            q = std::min(q, quality(p[0], p[1], p[2]));
            if (q < 0) return q;
        }
        return q;
    }

    // 4. polish: each inner corner of a poor triangle (Qt < 0.5) moves to whichever of three places
    // on the way to the mean of its neighbours raises the worst quality of its triangles the most;
    // the Delaunay property is restored after each pass
    void polish(int passes) {
        const size_t nb = size_t(in_.n);
        for (int pass = 0; pass < passes; ++pass) {
            const size_t np = pts_.size(), nt = tv_.size();
            std::vector<char> todo(np, 0);
            bool any = false;
            for (size_t t = 0; t < nt; ++t) {
                const auto& v = tv_[t];
                if (quality(pts_[size_t(v[0])], pts_[size_t(v[1])], pts_[size_t(v[2])]) < 0.5)
                    for (int k = 0; k < 3; ++k)
                        if (size_t(v[k]) >= nb) {
                            todo[size_t(v[k])] = 1;
                            any = true;
                        }
            }
            if (!any) break;  // nothing to move (most small domains)
            std::vector<int> start, items;
            vertex_triangles(start, items, &todo);  // the poor triangles' corners' rows only
            bool moved = false;
            std::vector<std::pair<int, int>> touched;
            for (size_t v = nb; v < np; ++v) {
                if (!todo[v]) continue;
                const int k0 = start[v], k1 = start[v + 1];
                const Pt old = pts_[v];
                double cx = 0, cy = 0, n = 0;
                for (int k = k0; k < k1; ++k)
                    for (int e : tv_[size_t(items[size_t(k)])])
                        if (e != int(v)) {
                            cx += pts_[size_t(e)].x;
                            cy += pts_[size_t(e)].y;
                            n += 1;
                        }
                if (n == 0) continue;
                const Pt lap{cx / n, cy / n};  // each neighbour counted twice: the mean is the same
                double best = star_quality(int(v), old, items, k0, k1);
                Pt to = old;
                for (double f : {1.0, 0.5, 0.25}) {
                    const Pt x{old.x + f * (lap.x - old.x), old.y + f * (lap.y - old.y)};
                    const double q = star_quality(int(v), x, items, k0, k1);
                    if (q > best + 1e-3 && lens_->encroached(x) < 0) {
                        best = q;
                        to = x;
                    }
                }
                if (to.x != old.x || to.y != old.y) {
                    pts_[v] = to;
                    moved = true;
                    // only the edges of the triangles around a moved point can have stopped being
                    // locally Delaunay: the flips start from those
                    for (int k = k0; k < k1; ++k)
                        for (int e = 0; e < 3; ++e)
                            if (tn_[size_t(items[size_t(k)])][e] >= 0) touched.push_back({items[size_t(k)], e});
                }
            }
            if (!moved) break;
            lawson(touched, -1, nullptr);
        }
    }

    // Lawson flips until every edge is locally Delaunay. A large domain first flips within each
    // half (the triangles with all corners left, or all right, of the median x of its points) on two
    // threads, then from the edges of the other triangles on: the halves share no triangle, and a
    // flip keeps its triangles in their half, so the result does not depend on the threads
    void delaunay_flips() {
        const size_t nt = tv_.size();
        std::vector<std::pair<int, int>> stack;
        if (pts_.size() - size_t(in_.n) < kParallelPoints) {
            for (size_t t = 0; t < nt; ++t)
                for (int e = 0; e < 3; ++e)
                    if (tn_[t][e] > int(t)) stack.push_back({int(t), e});
            lawson(stack, -1, nullptr);
            return;
        }
        std::vector<double> xs;
        xs.reserve(pts_.size());
        for (const Pt& p : pts_) xs.push_back(p.x);
        std::nth_element(xs.begin(), xs.begin() + ptrdiff_t(xs.size() / 2), xs.end());
        const double xm = xs[xs.size() / 2];
        std::vector<char> own(nt);
        for (size_t t = 0; t < nt; ++t) {
            int left = 0;
            for (int v : tv_[t]) left += pts_[size_t(v)].x < xm ? 1 : 0;
            own[t] = left == 3 ? 0 : (left == 0 ? 1 : 2);
        }
        auto half = [&](int h) {
            std::vector<std::pair<int, int>> st;
            for (size_t t = 0; t < nt; ++t)
                if (own[t] == h)
                    for (int e = 0; e < 3; ++e)
                        if (tn_[t][e] > int(t) && own[size_t(tn_[t][e])] == h) st.push_back({int(t), e});
            lawson(st, h, own.data());
        };
        both_halves(half);
        for (size_t t = 0; t < nt; ++t)
            for (int e = 0; e < 3; ++e) {
                const int u = tn_[t][e];
                if (u > int(t) && (own[t] == 2 || own[size_t(u)] == 2)) stack.push_back({int(t), e});
            }
        lawson(stack, -1, nullptr);
    }

    // flip the edges on the stack (and those their flips make) that are not locally Delaunay; h >= 0:
    // only edges between two triangles with own[t] == h
    void lawson(std::vector<std::pair<int, int>>& stack, int h, const char* own) {
        size_t guard = 0;
        const size_t limit = 50 * tv_.size() + 1000;
        while (!stack.empty() && guard++ < limit) {
            const auto [t, e] = stack.back();
            stack.pop_back();
            const int u = tn_[size_t(t)][e];
            if (u < 0 || (h >= 0 && own[size_t(u)] != h)) continue;
            const auto& v = tv_[size_t(t)];
            int j = -1;
            for (int k = 0; k < 3; ++k)
                if (tn_[size_t(u)][k] == t) j = k;
            if (j < 0) continue;
            const int d = tv_[size_t(u)][j];
            if (incircle(pts_[size_t(v[0])], pts_[size_t(v[1])], pts_[size_t(v[2])], pts_[size_t(d)]) <= 0) continue;
            flip(t, e, u, j);
            for (int k = 0; k < 3; ++k) {
                if (tn_[size_t(t)][k] >= 0) stack.push_back({t, k});
                if (tn_[size_t(u)][k] >= 0) stack.push_back({u, k});
            }
        }
    }

    // flip the edge opposite vertex k of t (t = a,b,c; u = d,c,b) into t = a,b,d and u = a,d,c
    void flip(int t, int k, int u, int j) {
        const int a = tv_[size_t(t)][k], b = tv_[size_t(t)][(k + 1) % 3], c = tv_[size_t(t)][(k + 2) % 3];
        const int d = tv_[size_t(u)][j];
        const int n_ab = tn_[size_t(t)][(k + 2) % 3], n_ca = tn_[size_t(t)][(k + 1) % 3];
        const int n_bd = tn_[size_t(u)][(j + 1) % 3], n_dc = tn_[size_t(u)][(j + 2) % 3];
        tv_[size_t(t)] = {a, b, d};
        tn_[size_t(t)] = {n_bd, u, n_ab};
        tv_[size_t(u)] = {a, d, c};
        tn_[size_t(u)] = {n_dc, n_ca, t};
        ++stamp_[size_t(t)];
        ++stamp_[size_t(u)];
        if (n_bd >= 0)
            set_neighbour_by_edge(n_bd, d, b, t);
        else
            note_boundary(t, 0);
        if (n_ca >= 0)
            set_neighbour_by_edge(n_ca, a, c, u);
        else
            note_boundary(u, 1);
    }

    // ---- output -----------------------------------------------------------------------------------
    void emit() {
        for (const auto& v : tv_)
            if (orient(pts_[size_t(v[0])], pts_[size_t(v[1])], pts_[size_t(v[2])]) <= 0)
                throw std::runtime_error("a triangle folded during meshing");
        out_.pts = pts_;
        out_.tri = tv_;
    }

    struct Rim {
        int a, b, n;
    };

    const DomainIn& in_;
    DomainOut& out_;
    std::vector<Pt> bpts_, sa_, sb_, pts_;
    std::vector<double> bh_, hp_;
    double hmin_ = 0;
    std::vector<int> adj_start_;             // seg_index: the segments at each boundary point
    std::vector<std::pair<int, int>> adj_;   // (other point, segment)
    std::vector<int> seg_tri_;
    std::unique_ptr<SizeTree> tree_;
    std::unique_ptr<LensGrid> lens_;
    std::unique_ptr<Parity> parity_;
    std::vector<std::array<int, 3>> tv_, tn_;
    std::vector<uint32_t> stamp_;
    std::vector<char> mark_;
    std::priority_queue<Item> queue_;
    std::vector<int> cav_, slot_;
    std::vector<Rim> rim_;
    // initial_own's, and the buffers of depths() and adopt()
    std::vector<Pt> own_p_;
    std::vector<std::array<int, 3>> own_t_, own_n_;
    std::vector<char> own_mark_, own_found_, done_;
    std::vector<int> depth_, dq_, remap_, mine_, own_order_;
    std::vector<float> star_q_;  // each inner point's worst Qt around it, when smoothing last visited it
};

struct Result {
    std::vector<DomainOut> dom;
};

}  // namespace

extern "C" {

// Mesh n_dom domains (arrays as in cityseam.tri2d.mesh_domains); returns a handle for csm_count,
// csm_fetch and csm_free. Never throws: a failing domain carries its message.
void* csm_mesh(int64_t n_dom, const double* uv, const double* maxh, const int64_t* pt_off, const int64_t* seg,
               const int64_t* seg_off, const double* dom_maxh, double grading, int smooth, int threads) {
    Result* r = new Result;
    r->dom.resize(size_t(n_dom));
    std::vector<int64_t> order(static_cast<size_t>(n_dom));
    for (int64_t d = 0; d < n_dom; ++d) order[size_t(d)] = d;
    std::stable_sort(order.begin(), order.end(), [&](int64_t a, int64_t b) {
        return pt_off[a + 1] - pt_off[a] > pt_off[b + 1] - pt_off[b];
    });
    std::atomic<int64_t> next(0);
    auto work = [&]() {
        for (;;) {
            const int64_t k = next.fetch_add(1);
            if (k >= n_dom) return;
            const int64_t d = order[size_t(k)];
            DomainIn in{uv + 2 * pt_off[d], maxh + pt_off[d], int(pt_off[d + 1] - pt_off[d]), seg + 2 * seg_off[d],
                        int(seg_off[d + 1] - seg_off[d]), dom_maxh[d], grading, smooth, std::max(1, threads)};
            DomainOut& out = r->dom[size_t(d)];
            try {
                Mesher m(in, out);
                m.run();
            } catch (const std::exception& e) {
                out = DomainOut();
                out.error = e.what();
                if (out.error.empty()) out.error = "meshing failed";
            } catch (...) {
                out = DomainOut();
                out.error = "meshing failed";
            }
        }
    };
    const int nth = std::max(1, std::min<int>(threads, int(n_dom)));
    std::vector<std::thread> pool;
    for (int i = 1; i < nth; ++i) pool.emplace_back(work);
    work();
    for (auto& th : pool) th.join();
    return r;
}

// 0: output points, 1: output triangles, 2: failed domains, 3: inserted points
int64_t csm_count(void* handle, int what) {
    const Result* r = static_cast<Result*>(handle);
    int64_t n = 0;
    for (const DomainOut& d : r->dom) {
        if (what == 0) n += int64_t(d.pts.size());
        if (what == 1) n += int64_t(d.tri.size());
        if (what == 2) n += d.error.empty() ? 0 : 1;
        if (what == 3) n += d.inserted;
    }
    return n;
}

// out_uv (P,2), out_pt_off (D+1,), out_tri (T,3) domain-local, out_tri_off (D+1,),
// failed (F,) domain indices, messages (F, msg_len) NUL-terminated
void csm_fetch(void* handle, double* out_uv, int64_t* out_pt_off, int64_t* out_tri, int64_t* out_tri_off,
               int64_t* failed, char* messages, int64_t msg_len) {
    const Result* r = static_cast<Result*>(handle);
    const size_t nd = r->dom.size();
    int64_t f = 0;
    out_pt_off[0] = out_tri_off[0] = 0;
    for (size_t d = 0; d < nd; ++d) {
        const DomainOut& o = r->dom[d];
        out_pt_off[d + 1] = out_pt_off[d] + int64_t(o.pts.size());
        out_tri_off[d + 1] = out_tri_off[d] + int64_t(o.tri.size());
        if (!o.error.empty()) {
            failed[f] = int64_t(d);
            std::strncpy(messages + f * msg_len, o.error.c_str(), size_t(msg_len - 1));
            messages[f * msg_len + msg_len - 1] = 0;
            ++f;
        }
    }
    // the copies in contiguous runs of domains on a few threads (a city's faces give millions of
    // rows; each output row's place is fixed by the offsets, so the result is the same on any number)
    auto copy = [&](size_t d0, size_t d1) {
        for (size_t d = d0; d < d1; ++d) {
            const DomainOut& o = r->dom[d];
            double* uv = out_uv + 2 * out_pt_off[d];
            for (const Pt& q : o.pts) {
                *uv++ = q.x;
                *uv++ = q.y;
            }
            int64_t* t = out_tri + 3 * out_tri_off[d];
            for (const auto& v : o.tri)
                for (int k = 0; k < 3; ++k) *t++ = v[k];
        }
    };
    const int64_t work = out_pt_off[nd] + out_tri_off[nd];
    const int nth = int(std::max<int64_t>(1, std::min<int64_t>(std::min(4u, std::max(1u, std::thread::hardware_concurrency())),
                                                               work / 500000)));
    std::vector<std::thread> pool;
    size_t d0 = 0;
    for (int k = 1; k <= nth; ++k) {  // split where the cumulative work passes k / nth of it
        size_t d1 = nd;
        if (k < nth) {
            const int64_t goal = work * k / nth;
            d1 = d0;
            while (d1 < nd && out_pt_off[d1] + out_tri_off[d1] < goal) ++d1;
        }
        if (k < nth)
            pool.emplace_back(copy, d0, d1);
        else
            copy(d0, d1);
        d0 = d1;
    }
    for (auto& th : pool) th.join();
}

void csm_free(void* handle) { delete static_cast<Result*>(handle); }

// A 3D size field h(q) = min(hmax, min_i(w_i + grading |q - p_i|)) over n points p (n,3) with
// weights w (n,): csm_size_new -> handle, csm_size_add (more weighted points, in a second tree:
// the minimum over both trees is the minimum over all points, bit for bit), csm_size_query,
// csm_size_free.
struct SizeField3 {
    std::unique_ptr<SizeTree3> main, extra;
};

static std::unique_ptr<SizeTree3> size_tree(int64_t n, const double* p, const double* w, int threads) {
    std::vector<P3> pts(static_cast<size_t>(n));
    for (int64_t i = 0; i < n; ++i) pts[size_t(i)] = {p[3 * i], p[3 * i + 1], p[3 * i + 2]};
    return std::unique_ptr<SizeTree3>(new SizeTree3(std::move(pts), std::vector<double>(w, w + n), std::max(1, threads)));
}

void* csm_size_new(int64_t n, const double* p, const double* w, int threads) {
    SizeField3* f = new SizeField3;
    f->main = size_tree(n, p, w, threads);
    return f;
}

void csm_size_add(void* handle, int64_t n, const double* p, const double* w, int threads) {
    static_cast<SizeField3*>(handle)->extra = size_tree(n, p, w, threads);
}

// out (m,) = h at the m points q (m,3), on up to `threads` threads
void csm_size_query(void* handle, int64_t m, const double* q, double grading, double hmax, double* out,
                    int threads) {
    const SizeField3* f = static_cast<SizeField3*>(handle);
    const SizeTree3* extra = f->extra.get();
    auto field = [&](const P3& p, double best) {
        const double h = f->main->query(p, grading, best, true);
        return extra ? extra->query(p, grading, h, true) : h;
    };
    const int nth = std::max(1, std::min<int>(threads, int(m / 4096) + 1));
    // consecutive query points are mostly near each other (samples along a curve): h is
    // grading-Lipschitz, so the previous answer + grading x the step bounds this one from above
    // (inflated far beyond rounding), and the search starts from that bound; the minimum is the
    // same point and the same value as searched from hmax, bit for bit
    auto work = [&](int64_t lo, int64_t hi) {
        double prev_h = kInf;
        P3 prev{0.0, 0.0, 0.0};
        for (int64_t i = lo; i < hi; ++i) {
            const P3 p{q[3 * i], q[3 * i + 1], q[3 * i + 2]};
            const double warm = (prev_h + grading * dist(p, prev)) * (1.0 + 1e-12);
            out[i] = field(p, std::min(hmax, warm));
            if (out[i] >= warm) out[i] = field(p, hmax);  // cannot happen; kept exact
            prev_h = out[i];
            prev = p;
        }
    };
    std::vector<std::thread> pool;
    const int64_t step = (m + nth - 1) / nth;
    for (int k = 1; k < nth; ++k) pool.emplace_back(work, std::min(m, k * step), std::min(m, (k + 1) * step));
    work(0, std::min(m, step));
    for (auto& th : pool) th.join();
}

void csm_size_free(void* handle) { delete static_cast<SizeField3*>(handle); }

}  // extern "C"

// The contact search of a wheel on a heightfield in C++ (included by _kernel.cpp).
//
// pin_nh/ground.py finds a thin disk's contact point on a curved ground by Newton's method on
// the rim angle (_rim_newton), evaluating the heightfield's bicubic cell polynomials
// (Heightfield._local) at every iterate; on a heightfield that search runs a few times per wheel
// and step. HeightfieldGrid does the same arithmetic, in the same order, on the same per-cell
// coefficients; the Python functions stay the reference (tests compare both) and word the errors:
// rim() returns a code for them.
#include <cmath>

namespace {

class HeightfieldGrid {
 public:
  // cells: float64 array (ny - 1, nx - 1, 16), A[k, l] at 4 k + l; grid: (x0, y0, dx, dy, x1, y1)
  HeightfieldGrid(bp::object cells, bp::tuple grid) : cells_obj_(cells) {
    const long rows = bp::extract<long>(cells.attr("shape")[0]), cols = bp::extract<long>(cells.attr("shape")[1]);
    cells_.attach(cells, rows * cols * 16, "heightfield cells");
    ncx_ = cols;
    last_i_ = cols - 1;
    last_j_ = rows - 1;
    double* g[] = {&x0_, &y0_, &dx_, &dy_, &x1_, &y1_};
    for (int k = 0; k < 6; ++k) *g[k] = bp::extract<double>(grid[k]);
  }

  // Heightfield.local: false outside the domain
  bool local(double x, double y, double* out) const {
    if (!(x0_ <= x && x <= x1_ && y0_ <= y && y <= y1_)) return false;
    const double fu = (x - x0_) / dx_, fv = (y - y0_) / dy_;
    long i = static_cast<long>(fu), j = static_cast<long>(fv);
    if (i > last_i_) i = last_i_;
    if (j > last_j_) j = last_j_;
    const double u = fu - i, v = fv - j;
    const double* a = cells_.data() + (j * ncx_ + i) * 16;
    const double b0 = a[0] + v * (a[1] + v * (a[2] + v * a[3])), b1 = a[4] + v * (a[5] + v * (a[6] + v * a[7]));
    const double b2 = a[8] + v * (a[9] + v * (a[10] + v * a[11])), b3 = a[12] + v * (a[13] + v * (a[14] + v * a[15]));
    const double c0 = a[1] + v * (2.0 * a[2] + 3.0 * v * a[3]), c1 = a[5] + v * (2.0 * a[6] + 3.0 * v * a[7]);
    const double c2 = a[9] + v * (2.0 * a[10] + 3.0 * v * a[11]), c3 = a[13] + v * (2.0 * a[14] + 3.0 * v * a[15]);
    const double e0 = 2.0 * a[2] + 6.0 * v * a[3], e1 = 2.0 * a[6] + 6.0 * v * a[7];
    const double e2 = 2.0 * a[10] + 6.0 * v * a[11], e3 = 2.0 * a[14] + 6.0 * v * a[15];
    out[0] = b0 + u * (b1 + u * (b2 + u * b3));
    out[1] = (b1 + u * (2.0 * b2 + 3.0 * u * b3)) / dx_;
    out[2] = (c0 + u * (c1 + u * (c2 + u * c3))) / dy_;
    out[3] = (2.0 * b2 + 6.0 * u * b3) / (dx_ * dx_);
    out[4] = (c1 + u * (2.0 * c2 + 3.0 * u * c3)) / (dx_ * dy_);
    out[5] = (e0 + u * (e1 + u * (e2 + u * e3))) / (dy_ * dy_);
    return true;
  }

  bp::object local_py(double x, double y) const {
    double h[6];
    if (!local(x, y, h)) return bp::object();
    return bp::make_tuple(h[0], h[1], h[2], h[3], h[4], h[5]);
  }

  // _rim_newton: (0, h, h_x, h_y, h_xx, h_xy, h_yy) at the rim's lowest point, or (code, x, y) with
  // code 1: (x, y) outside the domain, 2: the ground curves more sharply than the rim at (x, y),
  // 3: the starting direction lies near the axle. seed: None or (x, y, h, h_x, h_y, h_xx, h_xy, h_yy).
  bp::tuple rim(bp::object C, bp::object axle, double r, bp::object start, bp::object seed, double near, double tol,
                int iterations) const {
    const double cx = bp::extract<double>(C[0]), cy = bp::extract<double>(C[1]);
    const double ax = bp::extract<double>(axle[0]), ay = bp::extract<double>(axle[1]), az = bp::extract<double>(axle[2]);
    const double u0 = bp::extract<double>(start[0]), u1 = bp::extract<double>(start[1]), u2 = bp::extract<double>(start[2]);
    bool seeded = !seed.is_none();
    double s[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    if (seeded)
      for (int k = 0; k < 8; ++k) s[k] = bp::extract<double>(seed[k]);
    const double ua = u0 * ax + u1 * ay + u2 * az;
    double ux = u0 - ua * ax, uy = u1 - ua * ay, uz = u2 - ua * az;
    const double un = std::sqrt(ux * ux + uy * uy + uz * uz);
    if (!(un > 0.5)) return bp::make_tuple(3, 0.0, 0.0);
    ux = ux / un;
    uy = uy / un;
    uz = uz / un;
    const double wx = ay * uz - az * uy, wy = az * ux - ax * uz, wz = ax * uy - ay * ux;
    double theta = 0.0, h[6];
    for (int it = 0; it < iterations; ++it) {
      const double co = std::cos(theta), si = std::sin(theta);
      const double dx = co * ux + si * wx, dy = co * uy + si * wy, dz = co * uz + si * wz;
      const double ex = ay * dz - az * dy, ey = az * dx - ax * dz, ez = ax * dy - ay * dx;
      const double px = cx + r * dx, py = cy + r * dy;
      double hx, hy, hxx, hxy, hyy;
      if (seeded && std::abs(px - s[0]) <= near && std::abs(py - s[1]) <= near) {
        const double ox = px - s[0], oy = py - s[1];
        hxx = s[5];
        hxy = s[6];
        hyy = s[7];
        hx = s[3] + hxx * ox + hxy * oy;
        hy = s[4] + hxy * ox + hyy * oy;
      } else {
        if (!local(px, py, h)) return bp::make_tuple(1, px, py);
        hx = h[1];
        hy = h[2];
        hxx = h[3];
        hxy = h[4];
        hyy = h[5];
      }
      seeded = false;
      const double f1 = r * (ez - hx * ex - hy * ey);
      const double f2 = -r * r * (hxx * ex * ex + 2 * hxy * ex * ey + hyy * ey * ey) - r * (dz - hx * dx - hy * dy);
      if (!(f2 > 0)) return bp::make_tuple(2, px, py);
      const double step = f1 / f2;
      theta -= step;
      if (std::abs(step) <= tol) break;
    }
    const double co = std::cos(theta), si = std::sin(theta);
    const double px = cx + r * (co * ux + si * wx), py = cy + r * (co * uy + si * wy);
    if (!local(px, py, h)) return bp::make_tuple(1, px, py);
    return bp::make_tuple(0, h[0], h[1], h[2], h[3], h[4], h[5]);
  }

 private:
  bp::object cells_obj_;  // keeps the coefficient array alive
  Buffer cells_;
  long ncx_ = 0, last_i_ = 0, last_j_ = 0;
  double x0_ = 0, y0_ = 0, dx_ = 1, dy_ = 1, x1_ = 0, y1_ = 0;
};

void register_ground() {
  bp::class_<HeightfieldGrid, boost::noncopyable>(
      "HeightfieldGrid", "A heightfield's bicubic cells and the contact search of a disk on them (pin_nh.ground).",
      bp::init<bp::object, bp::tuple>(bp::args("self", "cells", "grid")))
      .def("local", &HeightfieldGrid::local_py, bp::args("self", "x", "y"))
      .def("rim", &HeightfieldGrid::rim,
           bp::args("self", "C", "axle", "r", "start", "seed", "near", "tol", "iterations"));
}

}  // namespace

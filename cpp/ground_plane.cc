#include "ground_plane.h"

#include <pcl/filters/voxel_grid.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>
#include <pcl/sample_consensus/method_types.h>
#include <pcl/sample_consensus/model_types.h>
#include <pcl/segmentation/sac_segmentation.h>
#include <pcl/conversions.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "terrain_geometry/src/bridge.rs.h"

namespace terrain {
namespace {

constexpr double kDegToRad = M_PI / 180.0;
// Points that vote in each Hough stage; more only sharpens a peak that is already clear.
constexpr size_t kMaxVoters = 2000;
// Points read from the input cloud (evenly strided), for voxelizing and for refinement.
constexpr size_t kMaxSampled = 60000;

pcl::PointCloud<pcl::PointXYZ>::Ptr finite_cloud(rust::Slice<const float> xyz) {
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  const size_t n = xyz.size() / 3;
  cloud->points.reserve(n);
  for (size_t i = 0; i < n; ++i) {
    const float x = xyz[3 * i], y = xyz[3 * i + 1], z = xyz[3 * i + 2];
    if (std::isfinite(x) && std::isfinite(y) && std::isfinite(z)) cloud->points.emplace_back(x, y, z);
  }
  cloud->width = static_cast<uint32_t>(cloud->points.size());
  cloud->height = 1;
  cloud->is_dense = true;
  return cloud;
}

pcl::PointCloud<pcl::PointXYZ>::Ptr voxelize(const pcl::PointCloud<pcl::PointXYZ>::Ptr &in, float leaf_m) {
  if (leaf_m <= 0.0f || in->empty()) return in;
  auto out = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  pcl::VoxelGrid<pcl::PointXYZ> grid;
  grid.setInputCloud(in);
  grid.setLeafSize(leaf_m, leaf_m, leaf_m);
  grid.filter(*out);
  return out;
}

// Points as structure-of-arrays, so the voting loops vectorise.
struct Soa {
  std::vector<float> x, y, z;
  Soa() = default;
  // The finite points of an x y z slice, taking every k-th so that at most about `max_points`
  // are read: a 640x480 stereo cloud's 300k points say no more about a plane than 60k evenly
  // spread ones, and copying them all would cost more than the whole fit.
  Soa(rust::Slice<const float> xyz, size_t max_points) {
    const size_t n = xyz.size() / 3;
    const size_t k = std::max<size_t>(1, (n + max_points - 1) / std::max<size_t>(max_points, 1));
    x.reserve(n / k + 1);
    y.reserve(n / k + 1);
    z.reserve(n / k + 1);
    for (size_t i = 0; i < n; i += k) {
      const float a = xyz[3 * i], b = xyz[3 * i + 1], c = xyz[3 * i + 2];
      if (std::isfinite(a) && std::isfinite(b) && std::isfinite(c)) push(a, b, c);
    }
  }
  explicit Soa(const pcl::PointCloud<pcl::PointXYZ> &c) {
    x.reserve(c.size());
    y.reserve(c.size());
    z.reserve(c.size());
    for (const auto &p : c.points) {
      x.push_back(p.x);
      y.push_back(p.y);
      z.push_back(p.z);
    }
  }
  size_t size() const { return x.size(); }
  void push(float a, float b, float c) {
    x.push_back(a);
    y.push_back(b);
    z.push_back(c);
  }
};

// Voxel-grid downsampling keeping the first point of each occupied voxel, through an
// open-addressing hash of voxel keys: O(n), where PCL's VoxelGrid sorts every point
// (O(n log n), over 10 ms for a 300k-point stereo cloud on its own). For voting the
// representative point does not matter; only the even density does.
Soa voxel_first(const Soa &in, float leaf_m) {
  if (leaf_m <= 0.0f || in.size() == 0) return in;
  size_t cap = 1;
  while (cap < 2 * in.size()) cap <<= 1;
  std::vector<uint64_t> table(cap, 0);  // 0 = empty; keys are offset to be non-zero
  const float inv = 1.0f / leaf_m;
  Soa out;
  for (size_t i = 0; i < in.size(); ++i) {
    // Offset before truncating, so truncation is floor for every coordinate in range.
    const int64_t ix = static_cast<int64_t>(in.x[i] * inv + float(1 << 20));
    const int64_t iy = static_cast<int64_t>(in.y[i] * inv + float(1 << 20));
    const int64_t iz = static_cast<int64_t>(in.z[i] * inv + float(1 << 20));
    if (ix < 0 || iy < 0 || iz < 0 || ix >= (1 << 21) || iy >= (1 << 21) || iz >= (1 << 21)) continue;  // > 50 km away
    const uint64_t key = (static_cast<uint64_t>(ix) << 42 | static_cast<uint64_t>(iy) << 21 | static_cast<uint64_t>(iz)) + 1;
    size_t h = static_cast<size_t>((key * 0x9E3779B97F4A7C15ull) >> 20) & (cap - 1);
    while (table[h] != 0 && table[h] != key) h = (h + 1) & (cap - 1);
    if (table[h] == 0) {
      table[h] = key;
      out.push(in.x[i], in.y[i], in.z[i]);
    }
  }
  return out;
}

// At most `max_points`, evenly strided (the vote's peak does not need every voxel).
Soa thin(const Soa &in, size_t max_points) {
  if (in.size() <= max_points || max_points == 0) return in;
  Soa out;
  const double step = static_cast<double>(in.size()) / max_points;
  for (size_t k = 0; k < max_points; ++k) {
    const size_t i = static_cast<size_t>(k * step);
    out.push(in.x[i], in.y[i], in.z[i]);
  }
  return out;
}

// The points within `band_m` of the plane n.p + d = 0.
Soa near_plane(const Soa &in, const Eigen::Vector3d &n, double d, double band_m) {
  Soa out;
  const float nx = n.x(), ny = n.y(), nz = n.z(), fd = d, fb = band_m;
  for (size_t i = 0; i < in.size(); ++i)
    if (std::abs(nx * in.x[i] + ny * in.y[i] + nz * in.z[i] + fd) <= fb) out.push(in.x[i], in.y[i], in.z[i]);
  return out;
}

Eigen::Vector3d orthogonal(const Eigen::Vector3d &n) {
  Eigen::Vector3d a = std::abs(n.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  return n.cross(a).normalized();
}

// Normals of a ball-accumulator cap (Borrmann et al. 2011): rings of equal polar step around
// `centre`, each ring with as many azimuth cells as its circumference holds, so cells are of
// roughly equal area and no orientation is favoured.
std::vector<Eigen::Vector3d> cap_normals(const Eigen::Vector3d &centre, double radius_deg, double step_deg) {
  std::vector<Eigen::Vector3d> normals{centre};
  const Eigen::Vector3d u = orthogonal(centre), v = centre.cross(u);
  const int rings = static_cast<int>(std::floor(radius_deg / step_deg + 1e-9));
  for (int k = 1; k <= rings; ++k) {
    const double theta = k * step_deg * kDegToRad;
    const int cells = std::max(1, static_cast<int>(std::lround(2.0 * M_PI * std::sin(theta) / (step_deg * kDegToRad))));
    for (int j = 0; j < cells; ++j) {
      const double phi = 2.0 * M_PI * j / cells;
      normals.push_back(std::cos(theta) * centre + std::sin(theta) * (std::cos(phi) * u + std::sin(phi) * v));
    }
  }
  return normals;
}

struct Peak {
  Eigen::Vector3d normal;
  double d = 0.0;
  uint32_t votes = 0;
};

// Votes every point into (normal, d) cells, where the plane is n.p + d = 0 and d is the
// sensor's height above it; returns the cell with most votes over a 3-bin window in d.
Peak vote(const Soa &pts, const std::vector<Eigen::Vector3d> &normals, double d_min, double d_max, double d_step) {
  const int bins = std::max(1, static_cast<int>(std::ceil((d_max - d_min) / d_step)));
  std::vector<uint32_t> acc(bins);
  Peak best;
  const size_t n = pts.size();
  for (const auto &nrm : normals) {
    std::fill(acc.begin(), acc.end(), 0u);
    const float nx = static_cast<float>(nrm.x()), ny = static_cast<float>(nrm.y()), nz = static_cast<float>(nrm.z());
    const float inv = static_cast<float>(1.0 / d_step), off = static_cast<float>(d_min);
    const float top = static_cast<float>(bins);
    for (size_t i = 0; i < n; ++i) {
      const float d = -(nx * pts.x[i] + ny * pts.y[i] + nz * pts.z[i]);
      // Truncation is floor for t >= 0, and t < 0 is out of range: no libm floor per vote
      // (baseline x86-64 has no SSE4.1 rounding instruction, so std::floor is a call).
      const float t = (d - off) * inv;
      if (t >= 0.0f && t < top) ++acc[static_cast<int>(t)];
    }
    for (int b = 0; b < bins; ++b) {
      const uint32_t score = acc[b] + (b > 0 ? acc[b - 1] : 0) + (b + 1 < bins ? acc[b + 1] : 0);
      if (score > best.votes) {
        best.votes = score;
        best.normal = nrm;
        best.d = d_min + (b + 0.5) * d_step;
      }
    }
  }
  return best;
}

// Weighted least squares (PCA) over the points within a shrinking band of the plane. Stereo
// depth noise grows with the square of the range, so each point is weighted by 1 / range^2
// (near ground dominates, as its heights are the ones that matter). Keeps the normal on the side
// of `towards`.
// The inlier band at a point: the fixed band, or wider where stereo's depth noise is larger.
// A depth error dz along the ray moves the point's height by dz * |n.p| / z, and stereo's depth
// error grows as z^2 * sigma_d / (f B): so the height noise is z * |n.p| * sigma_d / (f B).
struct Band {
  float fixed_m;
  // 2 * sigma_d / (f B) [1/m]: two sigma of height noise per metre of depth and of height; 0
  // where the stereo model is unknown.
  float per_m;
  // `sensor_dist_m` is |n.p|, the point's distance from the plane through the sensor.
  float at(float z, float sensor_dist_m) const { return std::max(fixed_m, per_m * std::abs(z) * std::abs(sensor_dist_m)); }
};

Band band_of(const HoughParams &p, double shrink = 1.0) {
  const double per = p.fb_px_m > 0.0 ? 2.0 * p.disparity_sigma_px / p.fb_px_m : 0.0;
  return Band{static_cast<float>(p.inlier_band_m * shrink), static_cast<float>(per * shrink)};
}

PlaneFit refine(const Soa &pts, Eigen::Vector3d n, double d, const HoughParams &params, const Eigen::Vector3d &towards) {
  PlaneFit fit{};
  for (const double shrink : {1.0, 0.66, 0.5, 0.5}) {
    // The band test in float and the six distinct moments accumulated in double: the
    // per-point work of an Eigen outer product, without its temporaries.
    const float nx = n.x(), ny = n.y(), nz = n.z(), fd = d;
    const Band band = band_of(params, shrink);
    double w0 = 0, sx = 0, sy = 0, sz = 0, sxx = 0, sxy = 0, sxz = 0, syy = 0, syz = 0, szz = 0;
    uint32_t count = 0, below = 0;
    for (size_t i = 0; i < pts.size(); ++i) {
      const float x = pts.x[i], y = pts.y[i], z = pts.z[i];
      const float r = nx * x + ny * y + nz * z + fd;
      // The point's own band: stereo noise scales with its depth and with how steeply its ray
      // meets the plane (|n.p| = |r - d|).
      const float b = band.at(z, r - fd);
      if (std::abs(r) > b) {
        // Well under the plane (twice its band and 10 cm more): no real ground lies there.
        if (shrink == 1.0 && r < -(2.0f * b + 0.1f)) ++below;
        continue;
      }
      const double px = x, py = y, pz = z;
      const double w = 1.0 / std::max(px * px + py * py + pz * pz, 0.25);
      const double wx = w * px, wy = w * py, wz = w * pz;
      w0 += w;
      sx += wx;
      sy += wy;
      sz += wz;
      sxx += wx * px;
      sxy += wx * py;
      sxz += wx * pz;
      syy += wy * py;
      syz += wy * pz;
      szz += wz * pz;
      ++count;
    }
    if (count < 3) break;
    const Eigen::Vector3d mean(sx / w0, sy / w0, sz / w0);
    Eigen::Matrix3d outer;
    outer << sxx, sxy, sxz, sxy, syy, syz, sxz, syz, szz;
    const Eigen::Matrix3d cov = outer / w0 - mean * mean.transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
    Eigen::Vector3d m = eig.eigenvectors().col(0);  // smallest eigenvalue first
    if (m.dot(towards) < 0) m = -m;
    n = m.normalized();
    d = -n.dot(mean);
    if (shrink == 1.0) {  // support is counted in the full band
      fit.inliers = count;
      fit.below = below;
    }
  }
  fit.normal_x = n.x();
  fit.normal_y = n.y();
  fit.normal_z = n.z();
  fit.d = d;
  return fit;
}

Eigen::Vector3d unit(double x, double y, double z) { return Eigen::Vector3d(x, y, z).normalized(); }

// One search: coarse cap around `centre`, fine cap around the coarse peak, refinement.
PlaneFit search(const Soa &pts, const Soa &full, const Eigen::Vector3d &centre, double radius_deg, double d_min, double d_max, const HoughParams &p,
                const Eigen::Vector3d &expected) {
  const Soa voters = thin(pts, kMaxVoters);
  const Peak coarse = vote(voters, cap_normals(centre, radius_deg, p.coarse_step_deg), d_min, d_max, p.d_step_m);
  if (coarse.votes == 0) {
    PlaneFit none{};
    none.points = static_cast<uint32_t>(pts.size());
    none.reason = 1;
    return none;
  }
  // The fine stage only needs the points the coarse plane could be resting on.
  const double fine_radius = 1.5 * p.coarse_step_deg;
  const Soa close = near_plane(pts, coarse.normal, coarse.d, 4 * p.d_step_m + std::sin(fine_radius * kDegToRad) * 10.0);
  const Peak fine = vote(thin(close, kMaxVoters), cap_normals(coarse.normal, fine_radius, p.fine_step_deg), coarse.d - 3 * p.d_step_m,
                         coarse.d + 3 * p.d_step_m, p.d_step_m / 2);
  // Support is judged on the voxel grid (even density); the plane itself comes from every point.
  const PlaneFit support = refine(pts, fine.normal, fine.d, p, expected);
  PlaneFit fit = refine(full, fine.normal, fine.d, p, expected);
  fit.inliers = support.inliers;
  fit.below = support.below;
  fit.votes = fine.votes;
  fit.points = static_cast<uint32_t>(pts.size());
  fit.tilt_deg = std::acos(std::clamp(unit(fit.normal_x, fit.normal_y, fit.normal_z).dot(expected), -1.0, 1.0)) / kDegToRad;
  // The first rule that fails is the reason (GroundRejection in ground.rs).
  if (fit.inliers < p.min_inliers)
    fit.reason = 1;
  else if (fit.inliers < p.min_inlier_fraction * pts.size())
    fit.reason = 2;
  else if (fit.below > p.max_below_ratio * fit.inliers)
    fit.reason = 3;
  else if (fit.tilt_deg > p.max_tilt_deg)
    fit.reason = 4;
  else if (fit.d < p.d_min_m || fit.d > p.d_max_m)
    fit.reason = 5;
  else
    fit.reason = 0;
  fit.found = fit.reason == 0;
  return fit;
}

}  // namespace

PlaneFit hough_ground_plane(rust::Slice<const float> xyz, const HoughParams &p) {
  const Soa full(xyz, kMaxSampled);
  const Soa pts = voxel_first(full, p.voxel_m);
  PlaneFit none{};
  none.points = static_cast<uint32_t>(pts.size());
  none.reason = 6;
  if (pts.size() < 3) return none;
  const Eigen::Vector3d expected = unit(p.expected_normal_x, p.expected_normal_y, p.expected_normal_z);
  if (p.use_prior) {
    // A consistent previous plane narrows the search to a small cap and height window.
    const Eigen::Vector3d prior = unit(p.prior_normal_x, p.prior_normal_y, p.prior_normal_z);
    PlaneFit fit = search(pts, full, prior, p.prior_radius_deg, p.prior_d - p.prior_d_window_m, p.prior_d + p.prior_d_window_m, p, expected);
    if (fit.found) {
      fit.used_prior = true;
      return fit;
    }
  }
  return search(pts, full, expected, p.max_tilt_deg, p.d_min_m, p.d_max_m, p, expected);
}

PlaneFit ransac_ground_plane(rust::Slice<const float> xyz, const HoughParams &p, int32_t max_iterations) {
  const auto cloud = voxelize(finite_cloud(xyz), p.voxel_m);
  PlaneFit fit{};
  fit.points = static_cast<uint32_t>(cloud->size());
  if (cloud->size() < 3) return fit;
  const Eigen::Vector3d expected = unit(p.expected_normal_x, p.expected_normal_y, p.expected_normal_z);
  pcl::SACSegmentation<pcl::PointXYZ> seg;
  seg.setOptimizeCoefficients(true);
  seg.setModelType(pcl::SACMODEL_PERPENDICULAR_PLANE);
  seg.setMethodType(pcl::SAC_RANSAC);
  seg.setAxis(expected.cast<float>());
  seg.setEpsAngle(p.max_tilt_deg * kDegToRad);
  seg.setDistanceThreshold(p.inlier_band_m);
  seg.setMaxIterations(max_iterations);
  seg.setInputCloud(cloud);
  pcl::PointIndices inliers;
  pcl::ModelCoefficients coeff;
  seg.segment(inliers, coeff);
  if (coeff.values.size() != 4) return fit;
  Eigen::Vector3d n(coeff.values[0], coeff.values[1], coeff.values[2]);
  double d = coeff.values[3];
  const double norm = n.norm();
  if (norm < 1e-9) return fit;
  n /= norm;
  d /= norm;
  if (n.dot(expected) < 0) {
    n = -n;
    d = -d;
  }
  fit.normal_x = n.x();
  fit.normal_y = n.y();
  fit.normal_z = n.z();
  fit.d = d;
  fit.inliers = static_cast<uint32_t>(inliers.indices.size());
  fit.votes = fit.inliers;
  fit.found = fit.inliers >= p.min_inliers;
  fit.reason = fit.found ? 0 : 1;
  return fit;
}

PcdCloud load_pcd(rust::Str path) {
  pcl::PCLPointCloud2 blob;
  const std::string file(path);
  if (pcl::io::loadPCDFile(file, blob) < 0) throw std::runtime_error("cannot read PCD file " + file);
  PcdCloud out{};
  out.width = blob.width;
  out.height = blob.height;
  bool has_xyz = false, has_rgb = false;
  for (const auto &f : blob.fields) {
    has_xyz |= f.name == "x";
    has_rgb |= f.name == "rgb" || f.name == "rgba";
  }
  if (has_rgb) {
    pcl::PointCloud<pcl::PointXYZRGBA> c;
    pcl::fromPCLPointCloud2(blob, c);
    for (const auto &p : c.points) {
      if (has_xyz) {
        out.xyz.push_back(p.x);
        out.xyz.push_back(p.y);
        out.xyz.push_back(p.z);
      }
      out.rgb.push_back(p.r);
      out.rgb.push_back(p.g);
      out.rgb.push_back(p.b);
    }
  } else if (has_xyz) {
    pcl::PointCloud<pcl::PointXYZ> c;
    pcl::fromPCLPointCloud2(blob, c);
    for (const auto &p : c.points) {
      out.xyz.push_back(p.x);
      out.xyz.push_back(p.y);
      out.xyz.push_back(p.z);
    }
  } else {
    throw std::runtime_error("PCD file " + file + " has neither x/y/z nor rgb fields");
  }
  return out;
}

}  // namespace terrain

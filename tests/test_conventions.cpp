// Conventions read from the animation (docs/CONVENTIONS.md) through the BVH
// reader: up axis carried by the root only, joint frames turned at random,
// units, crouching clips (the upper-decile rule), errors, overrides and the
// facing report. Every BVH text is built here from a standing human figure
// whose world joints are computed independently (double-precision FK of the
// figure and its clip).
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include <glm/gtc/quaternion.hpp>
#include <glm/mat3x3.hpp>
#include <glm/vec3.hpp>

#include "clip_fk.hpp"
#include "upe/fk.hpp"
#include "upe/io/bvh.hpp"
#include "upe/motion.hpp"

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

// Column-vector rotation matrices (glm is column-major: m[col][row]).
glm::dmat3 rot_x(double deg) {
  const double c = std::cos(deg * kDeg), s = std::sin(deg * kDeg);
  glm::dmat3 m(1.0);
  m[1][1] = c;
  m[1][2] = s;
  m[2][1] = -s;
  m[2][2] = c;
  return m;
}
glm::dmat3 rot_y(double deg) {
  const double c = std::cos(deg * kDeg), s = std::sin(deg * kDeg);
  glm::dmat3 m(1.0);
  m[0][0] = c;
  m[0][2] = -s;
  m[2][0] = s;
  m[2][2] = c;
  return m;
}
glm::dmat3 rot_z(double deg) {
  const double c = std::cos(deg * kDeg), s = std::sin(deg * kDeg);
  glm::dmat3 m(1.0);
  m[0][0] = c;
  m[0][1] = s;
  m[1][0] = -s;
  m[1][1] = c;
  return m;
}

// A uniformly random proper rotation.
glm::dmat3 random_rotation(std::mt19937& rng) {
  std::normal_distribution<double> g(0.0, 1.0);
  const glm::dquat q = glm::normalize(glm::dquat(g(rng), g(rng), g(rng), g(rng)));
  return glm::mat3_cast(q);
}

// A skeleton in file units: End Sites are leaves named "<parent>_end".
struct Figure {
  std::vector<std::string> names;
  std::vector<int> parents;
  std::vector<glm::dvec3> offsets;
  std::vector<char> end_site;
  int add(const std::string& name, int parent, glm::dvec3 offset, bool end = false) {
    names.push_back(end ? names[static_cast<std::size_t>(parent)] + "_end" : name);
    parents.push_back(parent);
    offsets.push_back(offset);
    end_site.push_back(end ? 1 : 0);
    return static_cast<int>(names.size()) - 1;
  }
  [[nodiscard]] std::size_t size() const { return names.size(); }
};

// A standing human in centimetres, Y up, facing +Z, its left along +X:
// 165 cm from the soles to the head's End Site, pelvis 95 cm above the soles.
Figure human_cm() {
  Figure f;
  const int hips = f.add("Hips", -1, {0, 95, 0});
  for (int side = 0; side < 2; ++side) {
    const std::string s = side == 0 ? "Left" : "Right";
    const double x = side == 0 ? 1.0 : -1.0;
    const int up = f.add(s + "UpLeg", hips, {9 * x, -5, 0});
    const int leg = f.add(s + "Leg", up, {0, -43, 0});
    const int foot = f.add(s + "Foot", leg, {0, -42, 0});
    f.add("", foot, {0, -5, 14}, true);
  }
  const int spine = f.add("Spine", hips, {0, 10, 0});
  const int spine1 = f.add("Spine1", spine, {0, 15, 0});
  const int neck = f.add("Neck", spine1, {0, 20, 0});
  const int head = f.add("Head", neck, {0, 10, 0});
  f.add("", head, {0, 15, 0}, true);
  for (int side = 0; side < 2; ++side) {
    const std::string s = side == 0 ? "Left" : "Right";
    const double x = side == 0 ? 1.0 : -1.0;
    const int arm = f.add(s + "Arm", spine1, {17 * x, 15, 0});
    const int fore = f.add(s + "ForeArm", arm, {28 * x, 0, 0});
    const int hand = f.add(s + "Hand", fore, {26 * x, 0, 0});
    f.add("", hand, {10 * x, 0, 0}, true);
  }
  return f;
}

// Per frame: the root's translation and every joint's local rotation
// (identity for End Sites), in file units and axes.
struct Clip {
  int frames = 0;
  std::size_t joints = 0;
  std::vector<glm::dvec3> root;
  std::vector<glm::dmat3> rot;  // frame-major
  glm::dmat3& at(int f, std::size_t j) { return rot[static_cast<std::size_t>(f) * joints + j]; }
  [[nodiscard]] const glm::dmat3& at(int f, std::size_t j) const {
    return rot[static_cast<std::size_t>(f) * joints + j];
  }
};

Clip rest_clip(const Figure& fig, int frames, glm::dvec3 root) {
  Clip c;
  c.frames = frames;
  c.joints = fig.size();
  c.root.assign(static_cast<std::size_t>(frames), root);
  c.rot.assign(static_cast<std::size_t>(frames) * fig.size(), glm::dmat3(1.0));
  return c;
}

// A few frames of a standing figure moving a little (every joint bends by up
// to 8 degrees, the root travels and sways), upright throughout.
Clip standing_clip(const Figure& fig, int frames = 8) {
  Clip c = rest_clip(fig, frames, {0, 0, 0});
  for (int f = 0; f < frames; ++f) {
    c.root[static_cast<std::size_t>(f)] = {3.0 * f, 95.0 + 2.0 * std::sin(0.9 * f), 4.0 * f};
    for (std::size_t j = 0; j < fig.size(); ++j) {
      if (fig.end_site[j] != 0) continue;
      const double a = 0.7 * f + 1.3 * double(j);
      const double amp = j == 0 ? 5.0 : 8.0;
      c.at(f, j) = rot_z(amp * std::sin(a)) * rot_y(amp * std::cos(a + 0.4)) * rot_x(amp * std::sin(a + 1.1));
    }
  }
  return c;
}

// The whole clip turned by a constant world rotation carried by the root.
Clip turn_world(Clip c, const glm::dmat3& w, int from = 0, int to = -1) {
  if (to < 0) to = c.frames;
  for (int f = from; f < to; ++f) {
    c.root[static_cast<std::size_t>(f)] = w * c.root[static_cast<std::size_t>(f)];
    c.at(f, 0) = w * c.at(f, 0);
  }
  return c;
}

// Figure and clip in another unit: lengths times k.
void scale_lengths(Figure& fig, Clip& clip, double k) {
  for (glm::dvec3& o : fig.offsets) o *= k;
  for (glm::dvec3& t : clip.root) t *= k;
}

// R = Rz(z) Ry(y) Rx(x), the BVH channels "Zrotation Yrotation Xrotation".
void euler_zyx_deg(const glm::dmat3& r, double& z, double& y, double& x) {
  // Row-major R_rc = r[c][r].
  const double r20 = r[0][2], r10 = r[0][1], r00 = r[0][0], r21 = r[1][2], r22 = r[2][2];
  y = std::asin(std::max(-1.0, std::min(1.0, -r20))) / kDeg;
  z = std::atan2(r10, r00) / kDeg;
  x = std::atan2(r21, r22) / kDeg;
}

std::string write_bvh(const Figure& fig, const Clip& clip) {
  std::string out = "HIERARCHY\n";
  std::vector<int> open;
  char buf[256];
  const auto indent = [&]() { return std::string(2 * open.size(), ' '); };
  for (std::size_t j = 0; j < fig.size(); ++j) {
    const int p = fig.parents[j];
    while (!open.empty() && open.back() != p) {
      open.pop_back();
      out += indent() + "}\n";
    }
    if (p < 0)
      out += "ROOT " + fig.names[j] + "\n";
    else if (fig.end_site[j] != 0)
      out += indent() + "End Site\n";
    else
      out += indent() + "JOINT " + fig.names[j] + "\n";
    out += indent() + "{\n";
    open.push_back(static_cast<int>(j));
    const glm::dvec3 o = fig.offsets[j];
    std::snprintf(buf, sizeof buf, "OFFSET %.12g %.12g %.12g\n", o.x, o.y, o.z);
    out += indent() + buf;
    if (p < 0)
      out += indent() + "CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n";
    else if (fig.end_site[j] == 0)
      out += indent() + "CHANNELS 3 Zrotation Yrotation Xrotation\n";
  }
  while (!open.empty()) {
    open.pop_back();
    out += indent() + "}\n";
  }
  out += "MOTION\nFrames: " + std::to_string(clip.frames) + "\nFrame Time: 0.0333333\n";
  for (int f = 0; f < clip.frames; ++f) {
    std::string line;
    for (std::size_t j = 0; j < fig.size(); ++j) {
      if (fig.end_site[j] != 0) continue;
      if (j == 0) {
        const glm::dvec3 t = clip.root[static_cast<std::size_t>(f)];
        std::snprintf(buf, sizeof buf, "%.12g %.12g %.12g ", t.x, t.y, t.z);
        line += buf;
      }
      double z = 0, y = 0, x = 0;
      euler_zyx_deg(clip.at(f, j), z, y, x);
      std::snprintf(buf, sizeof buf, "%.12f %.12f %.12f ", z, y, x);
      line += buf;
    }
    line.back() = '\n';
    out += line;
  }
  return out;
}

// Independent world positions of frame f, file units and axes.
std::vector<glm::dvec3> file_fk(const Figure& fig, const Clip& clip, int f) {
  std::vector<glm::dvec3> pos(fig.size());
  std::vector<glm::dmat3> g(fig.size());
  for (std::size_t j = 0; j < fig.size(); ++j) {
    const int p = fig.parents[j];
    if (p < 0) {
      g[j] = clip.at(f, j);
      pos[j] = clip.root[static_cast<std::size_t>(f)];
    } else {
      const std::size_t pp = static_cast<std::size_t>(p);
      g[j] = g[pp] * clip.at(f, j);
      pos[j] = pos[pp] + g[pp] * fig.offsets[j];
    }
  }
  return pos;
}

struct Read {
  upe::Status status = upe::Status::ok();
  upe::Skeleton skel;
  upe::Motion motion;
  upe::BvhInfo info;
  upe::convention::Resolved conv;
};

Read read(const std::string& text, const upe::BvhOptions& opt = {}) {
  Read r;
  r.status = upe::parse_bvh(text, opt, r.skel, r.motion, &r.info, &r.conv);
  return r;
}

Read read_ok(const std::string& text, const upe::BvhOptions& opt = {}) {
  Read r = read(text, opt);
  INFO(std::string(r.status.message()));
  REQUIRE(r.status.is_ok());
  REQUIRE(upe::validate_motion(r.skel, r.motion).is_ok());
  return r;
}

std::vector<glm::vec3> world(const Read& r) { return upe_test::clip_world_positions(r.skel, r.motion); }

float max_distance(const std::vector<glm::vec3>& a, const std::vector<glm::vec3>& b) {
  REQUIRE(a.size() == b.size());
  float worst = 0.0f;
  for (std::size_t i = 0; i < a.size(); ++i) worst = std::max(worst, glm::length(a[i] - b[i]));
  return worst;
}

// Expected world joints: scale * m * (independent file-space FK).
std::vector<glm::vec3> expected_world(const Figure& fig, const Clip& clip, double scale, const glm::dmat3& m) {
  std::vector<glm::vec3> out;
  for (int f = 0; f < clip.frames; ++f)
    for (const glm::dvec3& p : file_fk(fig, clip, f)) out.push_back(glm::vec3(scale * (m * p)));
  return out;
}

void check_vec(const glm::dvec3& got, const glm::dvec3& want, double tol = 1e-12) {
  CHECK(std::abs(got.x - want.x) <= tol);
  CHECK(std::abs(got.y - want.y) <= tol);
  CHECK(std::abs(got.z - want.z) <= tol);
}

}  // namespace

TEST_CASE("conventions: the standing figure reads as Y up, centimetres, facing +Z") {
  const Figure fig = human_cm();
  const Clip clip = standing_clip(fig);
  const Read r = read_ok(write_bvh(fig, clip));
  CHECK(r.conv.source_up == upe::Axis::pos_y);
  CHECK(r.conv.source_forward == upe::Axis::pos_z);
  CHECK(std::string(r.conv.unit_name) == "centimetres");
  CHECK(r.conv.scale == doctest::Approx(0.01));
  CHECK(r.conv.facing == upe::Axis::pos_z);
  CHECK(std::string(r.conv.facing_cue) == "mirror-named pairs");
  CHECK(r.conv.pelvis == 0);
  CHECK(r.conv.sample_count == 8);
  CHECK(r.conv.votes == 8);
  CHECK(r.conv.up_votes == 8);
  CHECK_FALSE(r.conv.up_given);
  CHECK_FALSE(r.conv.forward_given);
  REQUIRE(r.skel.joint_count() == static_cast<int>(fig.size()));
  for (std::size_t j = 0; j < fig.size(); ++j) CHECK(r.skel.names[j] == fig.names[j]);
  CHECK(max_distance(world(r), expected_world(fig, clip, 0.01, glm::dmat3(1.0))) < 1e-5f);
}

TEST_CASE("conventions: a Z-up world carried by the root only") {
  const Figure fig = human_cm();
  const Clip yup = standing_clip(fig);
  // Xrotation 90 on the root in every frame: the file's +Z is the figure's up,
  // its -Y the figure's forward; the rest offsets stay Y-up.
  const Clip zup = turn_world(yup, rot_x(90.0));
  const Read a = read_ok(write_bvh(fig, yup));
  const Read b = read_ok(write_bvh(fig, zup));
  CHECK(b.conv.source_up == upe::Axis::pos_z);
  CHECK(b.conv.source_forward == upe::Axis::neg_y);
  CHECK(b.info.source_up == upe::Axis::pos_z);
  CHECK(b.info.source_forward == upe::Axis::neg_y);
  CHECK(b.conv.up_votes == b.conv.votes);
  CHECK(b.conv.votes == 8);
  // (x, y, z) -> (x, z, -y), a proper rotation.
  check_vec(b.conv.m * glm::dvec3(1, 2, 3), {1, 3, -2}, 1e-12);
  CHECK(glm::determinant(b.conv.m) == doctest::Approx(1.0));
  check_vec(glm::dvec3(glm::mat3_cast(b.conv.qm) * glm::dvec3(1, 2, 3)), {1, 3, -2}, 1e-6);
  // The facing is reported in the file's axes: the figure looks along -Y.
  CHECK(b.conv.facing == upe::Axis::neg_y);
  CHECK(std::string(b.conv.unit_name) == "centimetres");
  CHECK(b.conv.scale == doctest::Approx(a.conv.scale));
  const std::vector<glm::vec3> wa = world(a), wb = world(b);
  CHECK(max_distance(wb, wa) < 1e-5f);
  CHECK(max_distance(wb, expected_world(fig, yup, 0.01, glm::dmat3(1.0))) < 1e-5f);
}

TEST_CASE("conventions: joint frames turned at random read the same world joints") {
  const Figure fig = human_cm();
  const Clip clip = standing_clip(fig);
  std::mt19937 rng(20240611u);
  for (int trial = 0; trial < 3; ++trial) {
    // C_j per joint (an End Site shares its parent's: it has no rotation).
    std::vector<glm::dmat3> c(fig.size());
    for (std::size_t j = 0; j < fig.size(); ++j)
      c[j] = fig.end_site[j] != 0 ? c[static_cast<std::size_t>(fig.parents[j])] : random_rotation(rng);
    Figure turned = fig;
    Clip tclip = clip;
    for (std::size_t j = 0; j < fig.size(); ++j) {
      const int p = fig.parents[j];
      const glm::dmat3 cp = p < 0 ? glm::dmat3(1.0) : c[static_cast<std::size_t>(p)];
      turned.offsets[j] = glm::transpose(cp) * fig.offsets[j];  // o'_j = C_p^T o_j, e'_j = C_j^T e_j
      for (int f = 0; f < clip.frames; ++f)
        tclip.at(f, j) = fig.end_site[j] != 0 ? glm::dmat3(1.0) : glm::transpose(cp) * clip.at(f, j) * c[j];
    }
    // The turned file's world joints equal the original's (independently).
    for (int f = 0; f < clip.frames; ++f) {
      const std::vector<glm::dvec3> pa = file_fk(fig, clip, f), pb = file_fk(turned, tclip, f);
      for (std::size_t j = 0; j < pa.size(); ++j) REQUIRE(glm::length(pa[j] - pb[j]) < 1e-9);
    }
    const Read a = read_ok(write_bvh(fig, clip));
    const Read b = read_ok(write_bvh(turned, tclip));
    INFO("trial " << trial);
    CHECK(b.conv.source_up == a.conv.source_up);
    CHECK(b.conv.source_forward == a.conv.source_forward);
    CHECK(std::string(b.conv.unit_name) == a.conv.unit_name);
    CHECK(b.conv.scale == a.conv.scale);
    CHECK(b.conv.source_height == doctest::Approx(a.conv.source_height).epsilon(1e-7));
    CHECK(b.conv.facing == a.conv.facing);
    const std::vector<glm::vec3> wb = world(b);
    CHECK(max_distance(wb, world(a)) < 1e-5f);
    CHECK(max_distance(wb, expected_world(fig, clip, 0.01, glm::dmat3(1.0))) < 1e-5f);
  }
}

TEST_CASE("conventions: the same figure in millimetres, inches, centimetres and metres") {
  struct Unit {
    const char* name;
    double per_cm;           // file units per centimetre
    double metres_per_unit;  // the expected scale
  };
  const Unit units[] = {
      {"millimetres", 10.0, 0.001}, {"inches", 1.0 / 2.54, 0.0254}, {"centimetres", 1.0, 0.01}, {"metres", 0.01, 1.0}};
  const Figure fig_cm = human_cm();
  const Clip clip_cm = standing_clip(fig_cm);
  const std::vector<glm::vec3> want = expected_world(fig_cm, clip_cm, 0.01, glm::dmat3(1.0));
  for (const Unit& u : units) {
    INFO(u.name);
    Figure fig = fig_cm;
    Clip clip = clip_cm;
    scale_lengths(fig, clip, u.per_cm);
    const Read r = read_ok(write_bvh(fig, clip));
    CHECK(std::string(r.conv.unit_name) == u.name);
    CHECK(std::string(r.info.unit_name) == u.name);
    CHECK(r.conv.scale == doctest::Approx(u.metres_per_unit).epsilon(1e-12));
    CHECK(r.conv.source_up == upe::Axis::pos_y);
    CHECK(max_distance(world(r), want) < 1e-5f);
  }
}

TEST_CASE("conventions: a crouching clip still reads as centimetres (upper-decile rule)") {
  const Figure fig = human_cm();
  // Crouch: thighs forward (horizontal), shins straight down, pelvis 52 cm
  // above the soles, head End Site at 122 cm. Standing: 95 cm and 165 cm.
  const auto clip_with = [&](int frames, int standing) {
    Clip c = rest_clip(fig, frames, {0, 52, 0});
    for (int f = 0; f < frames - standing; ++f) {
      for (const char* n : {"LeftUpLeg", "RightUpLeg"})
        c.at(f, static_cast<std::size_t>(upe::convention::find_name(fig.names, n))) = rot_x(-90.0);
      for (const char* n : {"LeftLeg", "RightLeg"})
        c.at(f, static_cast<std::size_t>(upe::convention::find_name(fig.names, n))) = rot_x(90.0);
    }
    for (int f = frames - standing; f < frames; ++f) c.root[static_cast<std::size_t>(f)] = {0, 95, 0};
    return c;
  };
  // The crouch's geometry, independently.
  {
    const Clip c = clip_with(1, 0);
    const std::vector<glm::dvec3> p = file_fk(fig, c, 0);
    double lo = 1e9, hi = -1e9;
    for (const glm::dvec3& v : p) {
      lo = std::min(lo, v.y);
      hi = std::max(hi, v.y);
    }
    REQUIRE(lo == doctest::Approx(0.0));
    REQUIRE(hi == doctest::Approx(122.0));
  }
  SUBCASE("standing in 4 of 20 frames (20%)") {
    const Clip clip = clip_with(20, 4);
    const Read r = read_ok(write_bvh(fig, clip));
    CHECK(r.conv.source_up == upe::Axis::pos_y);
    CHECK(std::string(r.conv.unit_name) == "centimetres");
    CHECK(r.conv.scale == doctest::Approx(0.01));
    CHECK(r.conv.source_height == doctest::Approx(122.0));    // lower median: a crouch
    CHECK(r.conv.standing_height == doctest::Approx(165.0));  // upper decile: standing
    CHECK(r.conv.pelvis_height == doctest::Approx(95.0));
    // A lower-median rule would have rejected centimetres (1.22 m < 1.25 m).
    CHECK(r.conv.source_height * 0.01 < 1.25);
    CHECK(max_distance(world(r), expected_world(fig, clip, 0.01, glm::dmat3(1.0))) < 1e-5f);
  }
  SUBCASE("standing in 1 of 20 frames (5%): no unit fits, normalised") {
    const Clip clip = clip_with(20, 1);
    const Read r = read_ok(write_bvh(fig, clip));
    CHECK(std::string(r.conv.unit_name) == "normalised");
    CHECK(r.conv.standing_height == doctest::Approx(122.0));
    CHECK(r.conv.scale == doctest::Approx(1.7 / 122.0));
  }
}

TEST_CASE("conventions: errors name what could not be inferred") {
  const Figure human = human_cm();
  SUBCASE("a single joint with frames") {
    Figure one;
    one.add("Hips", -1, {0, 95, 0});
    const Read r = read(write_bvh(one, standing_clip(one, 3)));
    REQUIRE_FALSE(r.status.is_ok());
    CHECK(std::string(r.status.message()).find("up axis") != std::string::npos);
    CHECK(r.skel.joint_count() == 0);
  }
  SUBCASE("a single chain is not a human either") {
    Figure chain;
    const int a = chain.add("Hips", -1, {0, 95, 0});
    const int b = chain.add("Spine", a, {0, 10, 0});
    chain.add("", b, {0, 10, 0}, true);
    const Read r = read(write_bvh(chain, standing_clip(chain, 3)));
    REQUIRE_FALSE(r.status.is_ok());
    CHECK(std::string(r.status.message()).find("up axis") != std::string::npos);
  }
  SUBCASE("all joints at one point") {
    Figure zero = human;
    for (glm::dvec3& o : zero.offsets) o = glm::dvec3(0.0);
    const Read r = read(write_bvh(zero, standing_clip(zero, 4)));
    REQUIRE_FALSE(r.status.is_ok());
    CHECK(std::string(r.status.message()).find("up axis") != std::string::npos);
  }
  // Lying on its back (root Xrotation -90: up becomes -Z) in half the frames.
  const Clip half = turn_world(standing_clip(human, 10), rot_x(-90.0), 5, 10);
  SUBCASE("lying down in 50% of the frames") {
    const Read r = read(write_bvh(human, half));
    REQUIRE_FALSE(r.status.is_ok());
    const std::string msg = r.status.message();
    CHECK(msg.find("ambiguous") != std::string::npos);
    CHECK(msg.find("+Y") != std::string::npos);
    CHECK(msg.find("-Z") != std::string::npos);
  }
  SUBCASE("the ambiguous clip reads fine with the up axis given") {
    upe::BvhOptions opt;
    opt.up = upe::Axis::pos_y;
    const Read r = read_ok(write_bvh(human, half), opt);
    CHECK(r.conv.up_given);
    CHECK_FALSE(r.conv.forward_given);
    CHECK(r.conv.source_up == upe::Axis::pos_y);
    CHECK(r.conv.source_forward == upe::Axis::pos_z);
    CHECK(std::string(r.conv.unit_name) == "centimetres");  // upper deciles: the standing half
    CHECK(max_distance(world(r), expected_world(human, half, 0.01, glm::dmat3(1.0))) < 1e-5f);
  }
  SUBCASE("a frame with nan values") {
    std::string text = write_bvh(human, standing_clip(human, 4));
    // The last frame line's first value.
    const std::size_t last = text.rfind('\n', text.size() - 2) + 1;
    const std::size_t space = text.find(' ', last);
    text.replace(last, space - last, "nan");
    const Read r = read(text);
    CHECK_FALSE(r.status.is_ok());
    CHECK(r.skel.joint_count() == 0);
  }
}

TEST_CASE("conventions: up, forward and scale given are used as given") {
  const Figure fig = human_cm();
  const Clip clip = standing_clip(fig);
  upe::BvhOptions opt;
  opt.up = upe::Axis::pos_y;
  opt.forward = upe::Axis::pos_x;
  opt.scale = 0.02f;
  const Read r = read_ok(write_bvh(fig, clip), opt);
  CHECK(r.conv.up_given);
  CHECK(r.conv.forward_given);
  CHECK(r.conv.source_up == upe::Axis::pos_y);
  CHECK(r.conv.source_forward == upe::Axis::pos_x);
  CHECK(r.conv.scale == static_cast<double>(0.02f));
  CHECK(std::string(r.conv.unit_name) == "explicit");
  CHECK(r.conv.up_votes == 0);
  // Rows of m: left = up x forward = -Z, up = +Y, forward = +X.
  glm::dmat3 m(0.0);
  m[2][0] = -1.0;
  m[1][1] = 1.0;
  m[0][2] = 1.0;
  check_vec(r.conv.m * glm::dvec3(1, 2, 3), m * glm::dvec3(1, 2, 3));
  CHECK(max_distance(world(r), expected_world(fig, clip, static_cast<double>(0.02f), m)) < 1e-5f);

  SUBCASE("only the scale given: up and forward still inferred") {
    upe::BvhOptions s;
    s.scale = 0.011f;
    const Read q = read_ok(write_bvh(fig, turn_world(clip, rot_x(90.0))), s);
    CHECK_FALSE(q.conv.up_given);
    CHECK_FALSE(q.conv.forward_given);
    CHECK(q.conv.source_up == upe::Axis::pos_z);
    CHECK(q.conv.scale == static_cast<double>(0.011f));
    CHECK(max_distance(world(q), expected_world(fig, clip, static_cast<double>(0.011f), glm::dmat3(1.0))) < 1e-5f);
  }
  SUBCASE("up and forward must be perpendicular") {
    upe::BvhOptions bad;
    bad.up = upe::Axis::pos_y;
    bad.forward = upe::Axis::neg_y;
    const Read q = read(write_bvh(fig, clip), bad);
    CHECK_FALSE(q.status.is_ok());
    CHECK(std::string(q.status.message()).find("perpendicular") != std::string::npos);
  }
}

TEST_CASE("conventions: the facing is reported, never applied") {
  const Figure fig = human_cm();
  const Clip clip = standing_clip(fig);
  // Root Yrotation 90: the figure faces +X (its left along -Z).
  const Clip turned = turn_world(clip, rot_y(90.0));
  const Read r = read_ok(write_bvh(fig, turned));
  CHECK(r.conv.facing == upe::Axis::pos_x);
  CHECK(std::string(r.conv.facing_cue) == "mirror-named pairs");
  CHECK(r.conv.source_up == upe::Axis::pos_y);
  CHECK(r.conv.source_forward == upe::Axis::pos_z);
  check_vec(r.conv.m * glm::dvec3(1, 2, 3), {1, 2, 3});
  // The world joints keep the turn.
  CHECK(max_distance(world(r), expected_world(fig, turned, 0.01, glm::dmat3(1.0))) < 1e-5f);

  SUBCASE("names without a side: the toes decide") {
    Figure plain = fig;
    for (std::size_t j = 0; j < plain.size(); ++j) plain.names[j] = "j" + std::to_string(j);
    const Read q = read_ok(write_bvh(plain, turned));
    CHECK(q.conv.facing == upe::Axis::pos_x);
    CHECK(std::string(q.conv.facing_cue) == "toes");
  }
}

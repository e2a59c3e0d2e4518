// BVH reader: FK against an independent numpy reference
// (tests/reference/bvh_fk_reference.py -> tests/data/bvh/fk_expected.csv),
// unit / up / facing inference on every shipped convention, options, and
// malformed input.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "clip_fk.hpp"
#include "upe/fk.hpp"
#include "upe/io/bvh.hpp"

namespace {

const std::string kBvhDir = std::string(UPE_TEST_DATA_DIR) + "/bvh/";

struct Fixture {
  const char* file;
  const char* unit;   // expected BvhInfo::unit_name
  upe::Axis up;       // expected source up
  upe::Axis forward;  // expected source forward
  const char* left_hip;
  const char* right_hip;
  const char* head;
  const char* left_foot;
  const char* left_toe_end;
};

const Fixture kFixtures[] = {
    {"mb2010_01_01", "cmu_units", upe::Axis::pos_y, upe::Axis::pos_z, "LeftUpLeg", "RightUpLeg", "Head", "LeftFoot",
     "LeftToeBase_end"},
    {"max_131_01", "cmu_units", upe::Axis::pos_y, upe::Axis::pos_z, "LeftHip", "RightHip", "Head", "LeftAnkle",
     "LeftToe_end"},
    {"max_scaled_131_01", "metres", upe::Axis::pos_y, upe::Axis::pos_z, "LeftHip", "RightHip", "Head", "LeftAnkle",
     "LeftToe_end"},
    {"daz_acrnn_salsa_01", "centimetres", upe::Axis::pos_y, upe::Axis::pos_z, "lThigh", "rThigh", "head", "lFoot",
     "lFoot_end"},
    {"daz_beemsoft_60_09", "normalised", upe::Axis::pos_y, upe::Axis::pos_z, "lThigh", "rThigh", "head", "lFoot",
     "lFoot_end"},
    {"m21_walk", "centimetres", upe::Axis::pos_y, upe::Axis::pos_z, "LeftUpLeg", "RightUpLeg", "Head", "LeftFoot",
     "LeftToeBase"},
    {"fair1_dab", "normalised", upe::Axis::pos_z, upe::Axis::neg_y, "LeftUpLeg", "RightUpLeg", "Head", "LeftFoot",
     "LeftToeBase_end"},
    {"fair1_wave_hello", "normalised", upe::Axis::pos_z, upe::Axis::neg_y, "LeftUpLeg", "RightUpLeg", "Head",
     "LeftFoot", "LeftToeBase_end"},
};

struct Loaded {
  upe::Skeleton skel;
  upe::Motion motion;
  upe::BvhInfo info;
};

Loaded load(const std::string& name, const upe::BvhOptions& opt = {}) {
  Loaded l;
  const upe::Status s = upe::read_bvh_file(kBvhDir + name + ".bvh", opt, l.skel, l.motion, &l.info);
  INFO((name + ": " + s.message()));
  REQUIRE(s.is_ok());
  REQUIRE(upe::validate_motion(l.skel, l.motion).is_ok());
  return l;
}

std::vector<glm::vec3> run_fk(const Loaded& l) { return upe_test::clip_world_positions(l.skel, l.motion); }

std::vector<glm::vec3> rest_fk(const upe::Skeleton& skel) {
  std::vector<glm::quat> rot(skel.rest_rotations);
  std::vector<glm::vec3> pos(rot.size());
  upe::FkJob job;
  job.skeleton = &skel;
  job.local_rotations = rot;
  job.world_positions = pos;
  REQUIRE(job.run().is_ok());
  return pos;
}

struct Expected {
  int frame;
  std::string joint;
  glm::vec3 p;
};

std::map<std::string, std::vector<Expected>> load_expected() {
  std::map<std::string, std::vector<Expected>> out;
  std::ifstream in(kBvhDir + "fk_expected.csv");
  REQUIRE(in.good());
  std::string line;
  std::getline(in, line);  // header
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    std::stringstream ss(line);
    std::string fixture, frame, joint, x, y, z;
    std::getline(ss, fixture, ',');
    std::getline(ss, frame, ',');
    std::getline(ss, joint, ',');
    std::getline(ss, x, ',');
    std::getline(ss, y, ',');
    std::getline(ss, z, ',');
    out[fixture].push_back({std::stoi(frame), joint, glm::vec3(std::stof(x), std::stof(y), std::stof(z))});
  }
  return out;
}

float extent_y(const std::vector<glm::vec3>& p, float& lowest) {
  float lo = p[0].y, hi = p[0].y;
  for (const glm::vec3& v : p) {
    lo = std::min(lo, v.y);
    hi = std::max(hi, v.y);
  }
  lowest = lo;
  return hi - lo;
}

upe::Status parse_text(const std::string& text, upe::Skeleton& s, upe::Motion& m, const upe::BvhOptions& opt = {}) {
  return upe::parse_bvh(text, opt, s, m);
}

bool mentions_line(const upe::Status& s, int line) {
  const std::string want = "line " + std::to_string(line) + ":";
  return std::string(s.message()).find(want) != std::string::npos;
}

// A small, valid, Y-up file in metres (1.7 m tall): pelvis, two legs, spine.
std::string tiny_bvh(const std::string& spine_channels = "CHANNELS 3 Zrotation Xrotation Yrotation",
                     const std::string& frames =
                         "Frames: 2\nFrame Time: 0.1\n"
                         "0 0.9 0  0 0 0  0 0 0  0 0 0  0 0 0\n"
                         "1 0.9 0  10 20 30  0 0 0  0 0 0  40 50 60\n") {
  return "HIERARCHY\n"                                                                 // 1
         "ROOT Hips\n"                                                                 // 2
         "{\n"                                                                         // 3
         "  OFFSET 0 0 0\n"                                                            // 4
         "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"  // 5
         "  JOINT LeftUpLeg\n"                                                         // 6
         "  {\n"                                                                       // 7
         "    OFFSET 0.1 0 0\n"                                                        // 8
         "    CHANNELS 3 Zrotation Xrotation Yrotation\n"                              // 9
         "    End Site\n"                                                              // 10
         "    {\n"                                                                     // 11
         "      OFFSET 0 -0.8 0.1\n"                                                   // 12
         "    }\n"                                                                     // 13
         "  }\n"                                                                       // 14
         "  JOINT RightUpLeg\n"                                                        // 15
         "  {\n"                                                                       // 16
         "    OFFSET -0.1 0 0\n"                                                       // 17
         "    CHANNELS 3 Zrotation Xrotation Yrotation\n"                              // 18
         "    End Site\n"                                                              // 19
         "    {\n"                                                                     // 20
         "      OFFSET 0 -0.8 0.1\n"                                                   // 21
         "    }\n"                                                                     // 22
         "  }\n"                                                                       // 23
         "  JOINT Spine\n"                                                             // 24
         "  {\n"                                                                       // 25
         "    OFFSET 0 0.4 0\n"                                                        // 26
         "    " +
         spine_channels +
         "\n"                        // 27
         "    JOINT Head\n"          // 28
         "    {\n"                   // 29
         "      OFFSET 0 0.3 0\n"    // 30
         "      End Site\n"          // 31
         "      {\n"                 // 32
         "        OFFSET 0 0.1 0\n"  // 33
         "      }\n"                 // 34
         "    }\n"                   // 35
         "  }\n"                     // 36
         "}\n"                       // 37
         "MOTION\n" +                // 38
         frames;                     // 39..
}

void check_near(const glm::vec3& a, const glm::vec3& b, float tol) {
  CHECK(std::abs(a.x - b.x) <= tol);
  CHECK(std::abs(a.y - b.y) <= tol);
  CHECK(std::abs(a.z - b.z) <= tol);
}

glm::quat euler_zxy_deg(float z, float x, float y) {
  const float d = 3.14159265358979f / 180.0f;
  return upe::quat_from_axis_angle({0, 0, 1}, z * d) * upe::quat_from_axis_angle({1, 0, 0}, x * d) *
         upe::quat_from_axis_angle({0, 1, 0}, y * d);
}

float quat_distance(const glm::quat& a, const glm::quat& b) {
  const float d = std::abs(a.w * b.w + a.x * b.x + a.y * b.y + a.z * b.z);
  return 1.0f - std::min(d, 1.0f);
}

}  // namespace

TEST_CASE("bvh: FK matches the independent numpy reference for every convention") {
  const auto expected = load_expected();
  REQUIRE(expected.size() == sizeof(kFixtures) / sizeof(kFixtures[0]));
  for (const Fixture& fx : kFixtures) {
    INFO(std::string(fx.file));
    const auto it = expected.find(fx.file);
    REQUIRE(it != expected.end());
    const Loaded l = load(fx.file);
    REQUIRE(l.motion.frame_count == 20);
    const std::vector<glm::vec3> pos = run_fk(l);
    const std::size_t n = static_cast<std::size_t>(l.skel.joint_count());
    std::size_t compared = 0;
    float worst = 0.0f;
    for (const Expected& e : it->second) {
      const int j = l.skel.find(e.joint);
      INFO("joint " << e.joint);
      REQUIRE(j >= 0);
      const glm::vec3 p = pos[static_cast<std::size_t>(e.frame) * n + static_cast<std::size_t>(j)];
      worst = std::max(worst, glm::length(p - e.p));
      ++compared;
    }
    INFO("worst error " << worst << " m over " << compared << " positions");
    CHECK(compared == 4 * n);  // the reference covers every joint, End Sites included
    CHECK(worst < 1e-4f);
  }
}

TEST_CASE("bvh: unit, up and facing inference for every convention") {
  for (const Fixture& fx : kFixtures) {
    INFO(std::string(fx.file));
    const Loaded l = load(fx.file);
    CHECK(std::string(l.info.unit_name) == fx.unit);
    CHECK(l.info.source_up == fx.up);
    CHECK(l.info.source_forward == fx.forward);
    const std::vector<glm::vec3> rest = rest_fk(l.skel);
    float floor_y = 0.0f;
    const float height = extent_y(rest, floor_y);
    const float hips = rest[0].y - floor_y;
    INFO("height " << height << " m, hips " << hips << " m, scale " << l.info.scale_applied);
    CHECK(height > 1.2f);
    CHECK(height < 2.2f);
    CHECK(hips > 0.8f);
    CHECK(hips < 1.1f);
    const auto at = [&](const char* name) {
      const int j = l.skel.find(name);
      INFO("joint " << std::string(name));
      REQUIRE(j >= 0);
      return rest[static_cast<std::size_t>(j)];
    };
    CHECK(at(fx.head).y > rest[0].y + 0.3f);  // Y up
    CHECK(at(fx.left_hip).x > 0.02f);         // +X is the character's left
    CHECK(at(fx.right_hip).x < -0.02f);
    CHECK(at(fx.left_toe_end).z > at(fx.left_foot).z + 0.05f);  // toes point +Z
  }
}

TEST_CASE("bvh: the explicit scale overrides inference") {
  upe::BvhOptions opt;
  opt.scale = 0.5f;
  const Loaded l = load("fair1_dab", opt);
  CHECK(std::string(l.info.unit_name) == "explicit");
  CHECK(l.info.scale_applied == 0.5f);
  // File: LeftLeg OFFSET 0 0 -10.74496 (Z up) -> 0.5 * (0, -10.74496, 0).
  const int leg = l.skel.find("LeftLeg");
  REQUIRE(leg >= 0);
  check_near(l.skel.rest_translations[static_cast<std::size_t>(leg)], {0.0f, -5.37248f, 0.0f}, 1e-6f);
  // Root translations scale too: first frame root -1.2344 -0.5247 25.0481 is frame 100 of dab.bvh;
  // whatever it is, it must be exactly 0.5 / inferred-scale times the default reading.
  const Loaded d = load("fair1_dab");
  const float ratio = 0.5f / d.info.scale_applied;
  check_near(l.motion.root_translations[3], d.motion.root_translations[3] * ratio, 1e-4f);
}

TEST_CASE("bvh: explicit axes override inference and must be perpendicular") {
  upe::BvhOptions opt;
  opt.up = upe::Axis::pos_y;  // wrong for FAIR on purpose: nothing is rotated
  opt.forward = upe::Axis::pos_z;
  opt.scale = 1.0f;
  const Loaded l = load("fair1_dab", opt);
  CHECK(l.info.source_up == upe::Axis::pos_y);
  const int leg = l.skel.find("LeftLeg");
  check_near(l.skel.rest_translations[static_cast<std::size_t>(leg)], {0.0f, 0.0f, -10.74496f}, 1e-5f);

  opt.forward = upe::Axis::neg_y;
  upe::Skeleton s;
  upe::Motion m;
  CHECK(upe::read_bvh_file(kBvhDir + "fair1_dab.bvh", opt, s, m).code() == upe::ErrorCode::invalid_argument);

  // Giving FAIR's true axes explicitly equals the inferred reading.
  upe::BvhOptions fair;
  fair.up = upe::Axis::pos_z;
  fair.forward = upe::Axis::neg_y;
  const Loaded a = load("fair1_dab", fair);
  const Loaded b = load("fair1_dab");
  REQUIRE(a.skel.joint_count() == b.skel.joint_count());
  for (std::size_t j = 0; j < a.skel.rest_translations.size(); ++j)
    check_near(a.skel.rest_translations[j], b.skel.rest_translations[j], 0.0f);
}

TEST_CASE("bvh: raw CMU units and bvh11's metre-scaled copy give the same motion") {
  const Loaded raw = load("max_131_01");
  const Loaded scaled = load("max_scaled_131_01");
  REQUIRE(raw.skel.joint_count() == scaled.skel.joint_count());
  const std::vector<glm::vec3> a = run_fk(raw);
  const std::vector<glm::vec3> b = run_fk(scaled);
  REQUIRE(a.size() == b.size());
  float worst = 0.0f;
  for (std::size_t i = 0; i < a.size(); ++i) worst = std::max(worst, glm::length(a[i] - b[i]));
  INFO("worst " << worst);
  CHECK(worst < 5e-4f);
}

TEST_CASE("bvh: End Sites are kept as <parent>_end joints or dropped") {
  const Loaded kept = load("mb2010_01_01");
  upe::BvhOptions opt;
  opt.keep_end_sites = false;
  const Loaded dropped = load("mb2010_01_01", opt);
  CHECK(kept.skel.joint_count() == 38);
  CHECK(dropped.skel.joint_count() == 31);
  CHECK(kept.skel.find("Head_end") >= 0);
  CHECK(dropped.skel.find("Head_end") < 0);
  const std::vector<glm::vec3> a = run_fk(kept);
  const std::vector<glm::vec3> b = run_fk(dropped);
  const std::size_t nk = 38, nd = 31;
  for (int f = 0; f < 20; f += 7)
    for (std::size_t j = 0; j < nd; ++j) {
      const int k = kept.skel.find(dropped.skel.names[j]);
      REQUIRE(k >= 0);
      check_near(a[static_cast<std::size_t>(f) * nk + static_cast<std::size_t>(k)],
                 b[static_cast<std::size_t>(f) * nd + j], 0.0f);
    }
}

TEST_CASE("bvh: channel order means R = product in listed order; position channels on any joint") {
  upe::Skeleton s;
  upe::Motion m;
  upe::BvhOptions opt;
  opt.scale = 1.0f;
  opt.up = upe::Axis::pos_y;
  opt.forward = upe::Axis::pos_z;
  SUBCASE("ZXY on the root") {
    REQUIRE(parse_text(tiny_bvh(), s, m, opt).is_ok());
    REQUIRE(m.frame_count == 2);
    CHECK(m.frame_time == doctest::Approx(0.1));
    CHECK(m.local_translations.empty());
    CHECK(quat_distance(m.local_rotations[static_cast<std::size_t>(m.joint_count)], euler_zxy_deg(10, 20, 30)) < 1e-6f);
    check_near(m.root_translations[1], {1.0f, 0.9f, 0.0f}, 1e-6f);
  }
  SUBCASE("a spine with interleaved position channels") {
    const std::string frames =
        "Frames: 1\nFrame Time: 0.1\n"
        "0 0.9 0  0 0 0  0 0 0  0 0 0  30 0.5 0 0 0.25 40\n";
    REQUIRE(parse_text(tiny_bvh("CHANNELS 6 Zrotation Xposition Yposition Xrotation Zposition Yrotation", frames), s, m,
                       opt)
                .is_ok());
    const int spine = s.find("Spine");
    REQUIRE(spine >= 0);
    REQUIRE(m.local_translations.size() == static_cast<std::size_t>(m.joint_count));
    check_near(m.local_translations[static_cast<std::size_t>(spine)], {0.5f, 0.0f, 0.25f}, 1e-6f);
    // Other joints keep their OFFSET.
    check_near(m.local_translations[static_cast<std::size_t>(s.find("Head"))], {0.0f, 0.3f, 0.0f}, 1e-6f);
    CHECK(quat_distance(m.local_rotations[static_cast<std::size_t>(spine)], euler_zxy_deg(30, 0, 40)) < 1e-6f);
  }
  SUBCASE("Z-up file: conversion is a rotation, not a mirror") {
    // The tiny skeleton read as if +Z were up and -Y forward must come out as
    // the exact rotation (x, y, z) -> (x, z, -y) of the file data.
    upe::BvhOptions zup = opt;
    zup.up = upe::Axis::pos_z;
    zup.forward = upe::Axis::neg_y;
    upe::Skeleton sz;
    upe::Motion mz;
    REQUIRE(parse_text(tiny_bvh(), sz, mz, zup).is_ok());
    REQUIRE(parse_text(tiny_bvh(), s, m, opt).is_ok());
    for (std::size_t j = 0; j < s.rest_translations.size(); ++j) {
      const glm::vec3 v = s.rest_translations[j];
      check_near(sz.rest_translations[j], {v.x, v.z, -v.y}, 1e-6f);
    }
    // World positions of a posed frame rotate the same way.
    Loaded a{s, m, {}}, b{sz, mz, {}};
    const std::vector<glm::vec3> pa = run_fk(a), pb = run_fk(b);
    for (std::size_t i = 0; i < pa.size(); ++i) check_near(pb[i], {pa[i].x, pa[i].z, -pa[i].y}, 1e-5f);
  }
}

TEST_CASE("bvh: malformed files are parse errors naming the line") {
  upe::Skeleton s;
  upe::Motion m;
  const std::string good = tiny_bvh();
  REQUIRE(parse_text(good, s, m).is_ok());
  const auto with_line = [&](int line_no, const std::string& replacement) {
    std::stringstream in(good);
    std::string out, l;
    for (int i = 1; std::getline(in, l); ++i) out += (i == line_no ? replacement : l) + "\n";
    return out;
  };
  struct Case {
    const char* what;
    std::string text;
    int line;
  };
  const Case cases[] = {
      {"missing '{' after JOINT", with_line(16, "  OFFSET 1 2 3"), 16},
      {"bad number in OFFSET", with_line(8, "    OFFSET 0.1 zero 0"), 8},
      {"unknown channel", with_line(9, "    CHANNELS 3 Zrotation Wrotation Yrotation"), 9},
      {"bad channel count", with_line(9, "    CHANNELS 7 Zrotation Xrotation Yrotation"), 9},
      {"duplicate channel", with_line(9, "    CHANNELS 3 Zrotation Zrotation Yrotation"), 9},
      {"CHANNELS in an End Site", with_line(12, "      CHANNELS 1 Xrotation"), 12},
      {"unexpected keyword", with_line(26, "    OFFSETS 0 0.4 0"), 26},
      {"missing closing brace", with_line(37, ""), 38},
      {"no HIERARCHY", with_line(1, "HIERARCH"), 1},
      {"bad frame count", with_line(39, "Frames: two"), 39},
      {"bad frame time", with_line(40, "Frame Time: -1"), 40},
      {"too few values on a motion line", with_line(41, "0 0.9 0  0 0 0  0 0 0  0 0 0  0 0"), 41},
      {"too many values on a motion line", with_line(42, "1 0.9 0  10 20 30  0 0 0  0 0 0  40 50 60 70"), 42},
      {"bad number on a motion line", with_line(42, "1 0.9 0  10 20 30  0 0 0  0 0 0  40 5O 60"), 42},
      {"non-finite number", with_line(42, "1 0.9 0  10 20 30  0 0 0  0 0 0  40 nan 60"), 42},
      {"fewer frames than Frames:", with_line(39, "Frames: 3"), 42},
      {"more frames than Frames:", with_line(39, "Frames: 1"), 42},
      {"duplicate joint name", with_line(15, "  JOINT LeftUpLeg"), 15},
  };
  for (const Case& c : cases) {
    INFO(std::string(c.what));
    const upe::Status st = parse_text(c.text, s, m);
    INFO(std::string(st.message()));
    CHECK(st.code() == upe::ErrorCode::parse_error);
    CHECK(mentions_line(st, c.line));
    CHECK(s.joint_count() == 0);  // outputs are cleared on failure
  }
}

TEST_CASE("bvh: tolerant of comments, blank lines, CRLF, tabs and brace on the name line") {
  std::string text = tiny_bvh();
  std::string crlf;
  for (const char c : text) {
    if (c == '\n')
      crlf += "\r\n";
    else
      crlf += c;
  }
  upe::Skeleton s;
  upe::Motion m;
  CHECK(parse_text("# exported by a tool\n\n" + crlf + "\n\n", s, m).is_ok());
  const std::size_t at = text.find("JOINT Spine\n  {");
  REQUIRE(at != std::string::npos);
  text.replace(at, std::string("JOINT Spine\n  {").size(), "JOINT Spine {\n\t// comment\n");
  CHECK(parse_text(text, s, m).is_ok());
  CHECK(s.find("Spine") >= 0);
}

TEST_CASE("bvh: missing file is an io_error") {
  upe::Skeleton s;
  upe::Motion m;
  const upe::Status st = upe::read_bvh_file(kBvhDir + "no_such_file.bvh", {}, s, m);
  CHECK(st.code() == upe::ErrorCode::io_error);
  CHECK(std::string(st.message()).find("no_such_file.bvh") != std::string::npos);
}

TEST_CASE("bvh: truncated and corrupted input never crashes") {
  std::ifstream in(kBvhDir + "fair1_dab.bvh", std::ios::binary);
  const std::string full((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  REQUIRE(full.size() > 1000);
  upe::Skeleton s;
  upe::Motion m;
  int ok = 0, errors = 0;
  // Every prefix length on a stride, and single-byte corruptions.
  for (std::size_t n = 0; n < full.size(); n += 97) {
    const upe::Status st = parse_text(full.substr(0, n), s, m);
    if (st.is_ok())
      ++ok;
    else
      ++errors;
    CHECK((st.is_ok() || st.code() == upe::ErrorCode::parse_error));
  }
  const char junk[] = {'{', '}', '\0', 'x', '-', '\n', ' ', '9', '\xff'};
  for (std::size_t i = 0; i < full.size(); i += 131) {
    std::string bad = full;
    bad[i] = junk[i % sizeof(junk)];
    const upe::Status st = parse_text(bad, s, m);
    if (st.is_ok())
      CHECK(upe::validate_motion(s, m).is_ok());
    else
      CHECK(st.message()[0] != '\0');
    if (st.is_ok())
      ++ok;
    else
      ++errors;
  }
  MESSAGE(ok << " inputs parsed, " << errors << " rejected");
  CHECK(errors > 0);
}

TEST_CASE("bvh: every BVH in shared/data reads with plausible units and facing") {
  const char* files[] = {
      "cmu_mocap/mb_friendly_2010/01_01.bvh",
      "cmu_mocap/mb_friendly_2010/walk_trial_unidentified.bvh",
      "cmu_mocap/max_friendly/131_02.bvh",
      "cmu_mocap/max_friendly/scaled_131_03.bvh",
      "cmu_mocap/daz_friendly_acrnn/standard.bvh",
      "cmu_mocap/daz_friendly_acrnn/martial/06.bvh",
      "cmu_mocap/daz_friendly_eunhoj/85_02.bvh",
      "cmu_mocap/daz_friendly_salsa_beemsoft/61_15_scaled.bvh",
      "cmu_mocap/m21_reduced_60fps/box-3.bvh",
      "cmu_mocap/m21_reduced_60fps/dance.bvh",
      "cmu_mocap/m21_reduced_60fps/t_rest_template.bvh",
      "fair_animated_drawings/fair1/jumping.bvh",
      "fair_animated_drawings/fair1/zombie.bvh",
  };
  for (const char* f : files) {
    const std::string path = std::string(UPE_SHARED_DATA_DIR) + "/" + f;
    if (!std::ifstream(path).good()) {
      MESSAGE("shared data not found, skipped: " << path);
      continue;
    }
    INFO(std::string(f));
    upe::Skeleton s;
    upe::Motion m;
    upe::BvhInfo info;
    const upe::Status st = upe::read_bvh_file(path, {}, s, m, &info);
    INFO(std::string(st.message()));
    REQUIRE(st.is_ok());
    CHECK(m.frame_count > 0);
    const std::vector<glm::vec3> rest = rest_fk(s);
    float floor_y = 0.0f;
    const float height = extent_y(rest, floor_y);
    INFO("unit " << std::string(info.unit_name) << ", height " << height);
    CHECK(height > 1.2f);
    CHECK(height < 2.2f);
    CHECK(rest[0].y - floor_y > 0.8f);
    CHECK(rest[0].y - floor_y < 1.1f);
    int left = -1;
    for (const char* name : {"LeftUpLeg", "LeftHip", "lThigh"})
      if (left < 0) left = s.find(name);
    REQUIRE(left >= 0);
    CHECK(rest[static_cast<std::size_t>(left)].x > 0.02f);
  }
}

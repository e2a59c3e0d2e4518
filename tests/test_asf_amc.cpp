// ASF/AMC reader: CMU 01_01 against cgspeed's BVH conversion of the same take
// (independent code and data), 131 bone lengths against the 3dsMax-friendly
// BVH of subject 131, the C * M * C^-1 convention on a synthetic skeleton,
// options, and malformed input.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "upe/fk.hpp"
#include "upe/io/asf_amc.hpp"
#include "upe/io/bvh.hpp"

namespace {

const std::string kAsfDir = std::string(UPE_TEST_DATA_DIR) + "/asf_amc/";
const std::string kBvhDir = std::string(UPE_TEST_DATA_DIR) + "/bvh/";

struct Clip {
  upe::Skeleton skel;
  upe::Motion motion;
  std::vector<glm::vec3> world;  // every frame, FkJob

  [[nodiscard]] glm::vec3 at(int frame, const std::string& joint) const {
    const int j = skel.find(joint);
    INFO("joint " << joint);
    REQUIRE(j >= 0);
    return world[static_cast<std::size_t>(frame) * static_cast<std::size_t>(skel.joint_count()) +
                 static_cast<std::size_t>(j)];
  }
};

void run_fk(Clip& c) {
  c.world.assign(c.motion.local_rotations.size(), glm::vec3(0.0f));
  upe::FkJob job;
  job.skeleton = &c.skel;
  job.batch = c.motion.frame_count;
  job.local_rotations = c.motion.local_rotations;
  job.root_translations = c.motion.root_translations;
  job.local_translations = c.motion.local_translations;
  job.world_positions = c.world;
  const upe::Status s = job.run();
  INFO(std::string(s.message()));
  REQUIRE(s.is_ok());
}

Clip load_asf_amc(const std::string& asf, const std::string& amc, const upe::AsfAmcOptions& opt = {},
                  upe::AsfAmcInfo* info = nullptr) {
  Clip c;
  const upe::Status s = upe::read_asf_amc_files(kAsfDir + asf, kAsfDir + amc, opt, c.skel, c.motion, info);
  INFO(std::string(s.message()));
  REQUIRE(s.is_ok());
  REQUIRE(upe::validate_motion(c.skel, c.motion).is_ok());
  run_fk(c);
  return c;
}

Clip load_bvh(const std::string& name) {
  Clip c;
  const upe::Status s = upe::read_bvh_file(kBvhDir + name, {}, c.skel, c.motion);
  INFO(std::string(s.message()));
  REQUIRE(s.is_ok());
  run_fk(c);
  return c;
}

std::string read_all(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  REQUIRE(in.good());
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// cgspeed MotionBuilder-friendly names -> CMU ASF joints (bone starts).
const std::pair<const char*, const char*> kMbToAsf[] = {
    {"Hips", "root"},
    {"LHipJoint", "lhipjoint"},
    {"LeftUpLeg", "lfemur"},
    {"LeftLeg", "ltibia"},
    {"LeftFoot", "lfoot"},
    {"LeftToeBase", "ltoes"},
    {"LeftToeBase_end", "ltoes_end"},
    {"RHipJoint", "rhipjoint"},
    {"RightUpLeg", "rfemur"},
    {"RightLeg", "rtibia"},
    {"RightFoot", "rfoot"},
    {"RightToeBase", "rtoes"},
    {"RightToeBase_end", "rtoes_end"},
    {"LowerBack", "lowerback"},
    {"Spine", "upperback"},
    {"Spine1", "thorax"},
    {"Neck", "lowerneck"},
    {"Neck1", "upperneck"},
    {"Head", "head"},
    {"Head_end", "head_end"},
    {"LeftShoulder", "lclavicle"},
    {"LeftArm", "lhumerus"},
    {"LeftForeArm", "lradius"},
    {"LeftHand", "lwrist"},
    {"LeftFingerBase", "lhand"},
    {"LeftHandIndex1", "lfingers"},
    {"LeftHandIndex1_end", "lfingers_end"},
    {"LThumb", "lthumb"},
    {"LThumb_end", "lthumb_end"},
    {"RightShoulder", "rclavicle"},
    {"RightArm", "rhumerus"},
    {"RightForeArm", "rradius"},
    {"RightHand", "rwrist"},
    {"RightFingerBase", "rhand"},
    {"RightHandIndex1", "rfingers"},
    {"RightHandIndex1_end", "rfingers_end"},
    {"RThumb", "rthumb"},
    {"RThumb_end", "rthumb_end"},
};

const char* asf_name_of(const char* mb) {
  for (const auto& p : kMbToAsf)
    if (std::string(p.first) == mb) return p.second;
  return nullptr;
}

bool mentions_line(const upe::Status& s, const char* file, int line) {
  const std::string want = std::string(file) + " line " + std::to_string(line) + ":";
  return std::string(s.message()).find(want) != std::string::npos;
}

// A two-bone ASF: root -> up (along +Y, 1 unit) -> side (along +X), with the
// bone frame of `up` turned 90 degrees about Z.
const char* kTinyAsf =
    "# tiny\n"                     // 1
    ":version 1.10\n"              // 2
    ":units\n"                     // 3
    "  length 1.0\n"               // 4
    "  angle deg\n"                // 5
    ":root\n"                      // 6
    "  order TX TY TZ RX RY RZ\n"  // 7
    "  axis XYZ\n"                 // 8
    "  position 0 0 0\n"           // 9
    "  orientation 0 0 0\n"        // 10
    ":bonedata\n"                  // 11
    "  begin\n"                    // 12
    "    id 1\n"                   // 13
    "    name up\n"                // 14
    "    direction 0 1 0\n"        // 15
    "    length 1\n"               // 16
    "    axis 0 0 90 XYZ\n"        // 17
    "    dof rx\n"                 // 18
    "    limits (-180 180)\n"      // 19
    "  end\n"                      // 20
    "  begin\n"                    // 21
    "    id 2\n"                   // 22
    "    name side\n"              // 23
    "    direction 1 0 0\n"        // 24
    "    length 2\n"               // 25
    "    axis 0 0 0 XYZ\n"         // 26
    "  end\n"                      // 27
    ":hierarchy\n"                 // 28
    "  begin\n"                    // 29
    "    root up\n"                // 30
    "    up side\n"                // 31
    "  end\n";                     // 32

const char* kTinyAmc =
    "#!OML:ASF tiny.asf\n"  // 1
    ":FULLY-SPECIFIED\n"    // 2
    ":DEGREES\n"            // 3
    "1\n"                   // 4
    "root 1 2 3 0 0 0\n"    // 5
    "up 90\n"               // 6
    "2\n"                   // 7
    "root 1 2 3 0 0 0\n"    // 8
    "up 0\n";               // 9

upe::AsfAmcOptions tiny_options() {
  upe::AsfAmcOptions o;
  o.scale = 1.0f;
  o.up = upe::Axis::pos_y;
  o.forward = upe::Axis::pos_z;
  return o;
}

std::string replace_line(const std::string& text, int line_no, const std::string& replacement) {
  std::stringstream in(text);
  std::string out, l;
  for (int i = 1; std::getline(in, l); ++i) out += (i == line_no ? replacement : l) + "\n";
  return out;
}

}  // namespace

TEST_CASE("asf/amc: CMU 01_01 reads in metres, Y up, facing +Z") {
  upe::AsfAmcInfo info;
  const Clip c = load_asf_amc("01.asf", "01_01_f600-618.amc", {}, &info);
  CHECK(std::string(info.unit_name) == "cmu_units");
  CHECK(info.scale_applied == doctest::Approx(0.0254 / 0.45));
  CHECK(info.source_up == upe::Axis::pos_y);
  CHECK(info.source_forward == upe::Axis::pos_z);
  CHECK(info.bone_count == 31);
  CHECK(c.motion.frame_count == 19);
  CHECK(c.motion.frame_time == doctest::Approx(1.0 / 120.0));
  CHECK(c.skel.joint_count() == 38);  // root + 30 bones + 7 bone tips
  CHECK(c.skel.names[0] == "root");
  // Rest: lfemur starts at the end of lhipjoint (direction * length).
  const int lfemur = c.skel.find("lfemur");
  REQUIRE(lfemur >= 0);
  const float u = 0.0254f / 0.45f;
  const glm::vec3 expect = glm::vec3(0.566809f, -0.746272f, 0.349008f) * (2.40479f * u);
  CHECK(glm::length(c.skel.rest_translations[static_cast<std::size_t>(lfemur)] - expect) < 1e-5f);
  // Facing: the left femur is on +X, toes point +Z.
  const int ltoes_end = c.skel.find("ltoes_end");
  REQUIRE(ltoes_end >= 0);
  CHECK(c.skel.rest_translations[static_cast<std::size_t>(ltoes_end)].z > 0.05f);
  CHECK(c.skel.rest_translations[static_cast<std::size_t>(lfemur)].x > 0.05f);
}

TEST_CASE("asf/amc: 01_01 matches cgspeed's BVH of the same take") {
  // BVH frame 0 is cgspeed's synthetic T-pose; BVH frame i + 1 is AMC frame 600 + i.
  const Clip asf = load_asf_amc("01.asf", "01_01_f600-618.amc");
  const Clip bvh = load_bvh("mb2010_01_01.bvh");
  REQUIRE(bvh.motion.frame_count == asf.motion.frame_count + 1);

  // (1) Absolute positions of the legs and lower spine: cgspeed keeps them exactly.
  const char* absolute[] = {"Hips",         "LHipJoint",       "LeftUpLeg",  "LeftLeg",  "LeftFoot",
                            "LeftToeBase",  "LeftToeBase_end", "RightUpLeg", "RightLeg", "RightFoot",
                            "RightToeBase", "LowerBack",       "Spine",      "Spine1"};
  float worst_abs = 0.0f;
  for (int f = 0; f < asf.motion.frame_count; ++f)
    for (const char* mb : absolute)
      worst_abs = std::max(worst_abs, glm::length(bvh.at(f + 1, mb) - asf.at(f, asf_name_of(mb))));
  INFO("worst absolute error " << worst_abs << " m");
  CHECK(worst_abs < 2e-4f);

  // (2) Every bone vector whose rest length both files agree on. cgspeed drops
  // the thorax length (Neck and the clavicles sit at Spine1), so absolute
  // positions above the thorax differ by design; the bone directions do not.
  float worst_bone = 0.0f;
  int bones = 0;
  for (int j = 1; j < bvh.skel.joint_count(); ++j) {
    const std::string& child = bvh.skel.names[static_cast<std::size_t>(j)];
    const std::string& parent = bvh.skel.names[static_cast<std::size_t>(bvh.skel.parents[static_cast<std::size_t>(j)])];
    const char* ac = asf_name_of(child.c_str());
    const char* ap = asf_name_of(parent.c_str());
    REQUIRE(ac != nullptr);
    REQUIRE(ap != nullptr);
    const int aj = asf.skel.find(ac);
    REQUIRE(aj >= 0);
    if (asf.skel.names[static_cast<std::size_t>(asf.skel.parents[static_cast<std::size_t>(aj)])] != ap) continue;
    const float rest_b = glm::length(bvh.skel.rest_translations[static_cast<std::size_t>(j)]);
    const float rest_a = glm::length(asf.skel.rest_translations[static_cast<std::size_t>(aj)]);
    if (std::abs(rest_a - rest_b) > 1e-3f) continue;
    ++bones;
    for (int f = 0; f < asf.motion.frame_count; ++f) {
      const glm::vec3 vb = bvh.at(f + 1, child) - bvh.at(f + 1, parent);
      const glm::vec3 va = asf.at(f, ac) - asf.at(f, ap);
      worst_bone = std::max(worst_bone, glm::length(vb - va));
    }
  }
  INFO("worst bone-vector error " << worst_bone << " m over " << bones << " bones");
  CHECK(bones >= 30);
  CHECK(worst_bone < 2e-4f);
}

TEST_CASE("asf/amc: subject 131 bone lengths equal the 3dsMax-friendly BVH of subject 131") {
  const Clip asf = load_asf_amc("131-dance.asf", "131_04-dance_f100-119.amc");
  const Clip bvh = load_bvh("max_131_01.bvh");
  // ASF bone (start joint -> next joint) vs BVH (joint -> child joint).
  const struct {
    const char* asf_from;
    const char* asf_to;
    const char* bvh_from;
    const char* bvh_to;
  } bones[] = {
      {"lfemur", "ltibia", "LeftHip", "LeftKnee"},          {"ltibia", "lfoot", "LeftKnee", "LeftAnkle"},
      {"rfemur", "rtibia", "RightHip", "RightKnee"},        {"rtibia", "rfoot", "RightKnee", "RightAnkle"},
      {"lhipjoint", "lfemur", "LHipJoint", "LeftHip"},      {"lfoot", "ltoes", "LeftAnkle", "LeftToe"},
      {"lhumerus", "lradius", "LeftShoulder", "LeftElbow"}, {"lradius", "lwrist", "LeftElbow", "LeftWrist"},
  };
  for (const auto& b : bones) {
    INFO((std::string(b.asf_from) + " vs " + b.bvh_from));
    const float la = glm::length(asf.at(0, b.asf_to) - asf.at(0, b.asf_from));
    const float lb = glm::length(bvh.at(0, b.bvh_to) - bvh.at(0, b.bvh_from));
    CHECK(la == doctest::Approx(lb).epsilon(1e-4));
  }
  // The README's check: lfemur 7.28989 units.
  CHECK(glm::length(asf.at(0, "ltibia") - asf.at(0, "lfemur")) == doctest::Approx(7.28989 * 0.0254 / 0.45));
}

TEST_CASE("asf/amc: local rotation is C * M * C^-1") {
  upe::Skeleton s;
  upe::Motion m;
  REQUIRE(upe::parse_asf_amc(kTinyAsf, kTinyAmc, tiny_options(), s, m).is_ok());
  REQUIRE(s.joint_count() == 4);  // root, up, side, side_end
  REQUIRE(m.frame_count == 2);
  Clip c{s, m, {}};
  run_fk(c);
  // Frame 0: `up` turns 90 degrees about its local x, which is world +Y (C = Rz(90)).
  // So the bone `side` (world +X, 2 units), starting at the end of `up` (1 unit
  // up), turns about +Y: +X -> -Z.
  const glm::vec3 root(1, 2, 3);
  CHECK(glm::length(c.at(0, "root") - root) < 1e-6f);
  CHECK(glm::length(c.at(0, "side") - (root + glm::vec3(0, 1, 0))) < 1e-6f);
  CHECK(glm::length(c.at(0, "side_end") - (root + glm::vec3(0, 1, -2))) < 1e-5f);
  // Frame 1: zero angles give the rest pose.
  CHECK(glm::length(c.at(1, "side_end") - (root + glm::vec3(2, 1, 0))) < 1e-6f);
  // Without the conjugation (L = M) the tip would go to (0, 1, 0) + 2 * Rx(90) * X = unchanged +X:
  // the check above therefore fails for L = M, and for L = C * M as well.
}

TEST_CASE("asf/amc: options: explicit scale, axes, End Sites, frame time") {
  upe::AsfAmcOptions opt;
  opt.scale = 0.01f;
  opt.keep_end_sites = false;
  opt.frame_time = 1.0 / 60.0;
  upe::AsfAmcInfo info;
  const Clip c = load_asf_amc("01.asf", "01_01_f600-618.amc", opt, &info);
  CHECK(std::string(info.unit_name) == "explicit");
  CHECK(c.skel.joint_count() == 31);
  CHECK(c.skel.find("ltoes_end") < 0);
  CHECK(c.motion.frame_time == doctest::Approx(1.0 / 60.0));
  const int lfemur = c.skel.find("lfemur");
  CHECK(glm::length(c.skel.rest_translations[static_cast<std::size_t>(lfemur)]) == doctest::Approx(0.0240479));

  upe::AsfAmcOptions bad;
  bad.up = upe::Axis::pos_y;
  bad.forward = upe::Axis::neg_y;
  upe::Skeleton s;
  upe::Motion m;
  CHECK(upe::read_asf_amc_files(kAsfDir + "01.asf", kAsfDir + "01_01_f600-618.amc", bad, s, m).code() ==
        upe::ErrorCode::invalid_argument);
  bad = tiny_options();
  bad.frame_time = 0.0;
  CHECK(upe::parse_asf_amc(kTinyAsf, kTinyAmc, bad, s, m).code() == upe::ErrorCode::invalid_argument);
}

TEST_CASE("asf/amc: malformed files are parse errors naming the line") {
  upe::Skeleton s;
  upe::Motion m;
  const upe::AsfAmcOptions opt = tiny_options();
  REQUIRE(upe::parse_asf_amc(kTinyAsf, kTinyAmc, opt, s, m).is_ok());
  struct Case {
    const char* what;
    std::string asf, amc;
    const char* file;
    int line;
  };
  const std::string asf = kTinyAsf, amc = kTinyAmc;
  const Case cases[] = {
      {"bad length unit", replace_line(asf, 4, "  length zero"), amc, "ASF", 4},
      {"bad angle unit", replace_line(asf, 5, "  angle grad"), amc, "ASF", 5},
      {"unknown root channel", replace_line(asf, 7, "  order TX TY TZ RX RY RW"), amc, "ASF", 7},
      {"bad axis order", replace_line(asf, 8, "  axis XXZ"), amc, "ASF", 8},
      {"bad direction number", replace_line(asf, 15, "    direction 0 one 0"), amc, "ASF", 15},
      {"direction too short", replace_line(asf, 15, "    direction 0 1"), amc, "ASF", 15},
      {"unsupported dof", replace_line(asf, 18, "    dof rx l"), amc, "ASF", 18},
      {"axis without order", replace_line(asf, 17, "    axis 0 0 90"), amc, "ASF", 17},
      {"missing end", replace_line(asf, 20, "    bodymass 1"), amc, "ASF", 21},
      {"bone without length", replace_line(asf, 25, ""), amc, "ASF", 21},
      {"duplicate bone", replace_line(asf, 23, "    name up"), amc, "ASF", 21},
      {"unknown bone in hierarchy", replace_line(asf, 31, "    up elbow"), amc, "ASF", 31},
      {"two parents", replace_line(asf, 31, "    up side up"), amc, "ASF", 31},
      {"bone not in hierarchy", replace_line(asf, 31, ""), amc, "ASF", 21},
      {"text outside a section", replace_line(asf, 2, "version 1.10"), amc, "ASF", 2},
      {"AMC: wrong value count", asf, replace_line(amc, 6, "up 90 1"), "AMC", 6},
      {"AMC: root value count", asf, replace_line(amc, 5, "root 1 2 3 0 0"), "AMC", 5},
      {"AMC: bad number", asf, replace_line(amc, 6, "up ninety"), "AMC", 6},
      {"AMC: unknown bone", asf, replace_line(amc, 6, "elbow 90"), "AMC", 6},
      {"AMC: bone twice", asf, replace_line(amc, 5, "up 1"), "AMC", 6},
      {"AMC: frame numbers skip", asf, replace_line(amc, 7, "3"), "AMC", 7},
      {"AMC: data before a frame number", asf, replace_line(amc, 4, "up 1"), "AMC", 4},
      {"AMC: bone without dofs given values", asf, replace_line(amc, 9, "side 1"), "AMC", 9},
      {"AMC: a frame without one of its bones", asf, replace_line(amc, 6, ""), "AMC", 4},
      {"AMC: bare frame numbers", asf, std::string(":DEGREES\n1\n2\n3\n"), "AMC", 2},
  };
  for (const Case& c : cases) {
    INFO(std::string(c.what));
    const upe::Status st = upe::parse_asf_amc(c.asf, c.amc, opt, s, m);
    INFO(std::string(st.message()));
    CHECK(st.code() == upe::ErrorCode::parse_error);
    CHECK(mentions_line(st, c.file, c.line));
    CHECK(s.joint_count() == 0);
  }
}

TEST_CASE("asf/amc: missing files are io_errors") {
  upe::Skeleton s;
  upe::Motion m;
  CHECK(upe::read_asf_amc_files(kAsfDir + "nope.asf", kAsfDir + "01_01_f600-618.amc", {}, s, m).code() ==
        upe::ErrorCode::io_error);
  CHECK(upe::read_asf_amc_files(kAsfDir + "01.asf", kAsfDir + "nope.amc", {}, s, m).code() == upe::ErrorCode::io_error);
}

TEST_CASE("asf/amc: truncated and corrupted input never crashes") {
  const std::string asf = read_all(kAsfDir + "01.asf");
  const std::string amc = read_all(kAsfDir + "01_01_f600-618.amc");
  upe::Skeleton s;
  upe::Motion m;
  int errors = 0;
  const char junk[] = {':', '(', '\0', 'x', '-', '\n', ' ', '9', '\xff', '#'};
  for (std::size_t i = 0; i < asf.size(); i += 37) {
    std::string bad = asf;
    bad[i] = junk[i % sizeof(junk)];
    const upe::Status a = upe::parse_asf_amc(bad, amc, {}, s, m);
    const upe::Status b = upe::parse_asf_amc(asf.substr(0, i), amc, {}, s, m);
    for (const upe::Status* st : {&a, &b}) {
      if (!st->is_ok()) ++errors;
      CHECK((st->is_ok() || st->code() == upe::ErrorCode::parse_error));
    }
  }
  for (std::size_t i = 0; i < amc.size(); i += 53) {
    std::string bad = amc;
    bad[i] = junk[i % sizeof(junk)];
    const upe::Status st = upe::parse_asf_amc(asf, bad, {}, s, m);
    if (st.is_ok())
      CHECK(upe::validate_motion(s, m).is_ok());
    else
      ++errors;
  }
  CHECK(errors > 0);
}

TEST_CASE("asf/amc: every ASF/AMC pair in shared/data reads") {
  const std::pair<const char*, const char*> pairs[] = {
      {"asf_amc/01.asf", "asf_amc/01_01.amc"},
      {"asf_amc/11.asf", "asf_amc/11_01.amc"},
      {"asf_amc_usc_mocapplayer/07-walk.asf", "asf_amc_usc_mocapplayer/07_05-walk.amc"},
      {"asf_amc_usc_mocapplayer/09-run.asf", "asf_amc_usc_mocapplayer/09_06-run.amc"},
      {"asf_amc_usc_mocapplayer/131-dance.asf", "asf_amc_usc_mocapplayer/131_04-dance.amc"},
  };
  const int frames[] = {2751, 0, 517, 141, 1086};
  for (std::size_t i = 0; i < sizeof(pairs) / sizeof(pairs[0]); ++i) {
    const std::string dir = std::string(UPE_SHARED_DATA_DIR) + "/cmu_mocap/";
    if (!std::ifstream(dir + pairs[i].first).good()) {
      MESSAGE("shared data not found, skipped: " << dir);
      continue;
    }
    INFO(std::string(pairs[i].second));
    upe::Skeleton s;
    upe::Motion m;
    upe::AsfAmcInfo info;
    const upe::Status st = upe::read_asf_amc_files(dir + pairs[i].first, dir + pairs[i].second, {}, s, m, &info);
    INFO(std::string(st.message()));
    REQUIRE(st.is_ok());
    if (frames[i] > 0) CHECK(m.frame_count == frames[i]);
    CHECK(m.frame_count > 0);
    CHECK(info.source_up == upe::Axis::pos_y);
    CHECK(info.source_forward == upe::Axis::pos_z);
  }
}

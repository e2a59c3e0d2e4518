// BVH writer: written clips read back to the same world positions.
#include <doctest/doctest.h>

#include <cstdio>
#include <string>
#include <vector>

#include "upe/fk.hpp"
#include "upe/io/bvh.hpp"
#include "upe/io/bvh_writer.hpp"

TEST_CASE("bvh writer: round trip through the reader, every fixture convention") {
  const char* files[] = {"mb2010_01_01.bvh", "daz_acrnn_salsa_01.bvh", "fair1_dab.bvh", "m21_walk.bvh",
                         "max_131_01.bvh"};
  for (const char* file : files) {
    CAPTURE(file);
    upe::Skeleton s, s2;
    upe::Motion m, m2;
    REQUIRE(upe::read_bvh_file(std::string(UPE_TEST_DATA_DIR) + "/bvh/" + file, {}, s, m).is_ok());
    const std::string out = std::string("/tmp/upe_bvh_writer_") + file;
    REQUIRE(upe::write_bvh_file(out, s, m).is_ok());
    const upe::Status st = upe::read_bvh_file(out, {}, s2, m2);
    REQUIRE_MESSAGE(st.is_ok(), st.message());
    std::remove(out.c_str());
    REQUIRE(s2.names == s.names);
    REQUIRE(m2.frame_count == m.frame_count);
    const std::size_t n = static_cast<std::size_t>(s.joint_count()) * static_cast<std::size_t>(m.frame_count);
    std::vector<glm::vec3> p(n), p2(n);
    upe::FkJob a{&s, m.frame_count, m.local_rotations, m.root_translations, {}, p, {}};
    upe::FkJob b{&s2, m.frame_count, m2.local_rotations, m2.root_translations, {}, p2, {}};
    REQUIRE(a.run().is_ok());
    REQUIRE(b.run().is_ok());
    float worst = 0.0f;
    for (std::size_t i = 0; i < n; ++i) worst = std::max(worst, glm::length(p[i] - p2[i]));
    CHECK(worst < 1e-4f);  // 6 significant digits
  }
}

TEST_CASE("bvh writer: Euler ZYX decomposition, gimbal lock included") {
  const glm::quat qs[] = {
      upe::quat_from_axis_angle(glm::normalize(glm::vec3(1, 2, 3)), 1.0f),
      upe::quat_from_axis_angle({0, 1, 0}, 1.5707963f) * upe::quat_from_axis_angle({1, 0, 0}, 0.3f),
      upe::quat_from_axis_angle({0, 1, 0}, -1.5707963f) * upe::quat_from_axis_angle({1, 0, 0}, -0.7f)};
  for (const glm::quat& q : qs) {
    const glm::dvec3 e = upe::euler_zyx_degrees(q) * (3.14159265358979 / 180.0);
    const glm::quat back = upe::quat_from_axis_angle({0, 0, 1}, float(e.x)) *
                           upe::quat_from_axis_angle({0, 1, 0}, float(e.y)) *
                           upe::quat_from_axis_angle({1, 0, 0}, float(e.z));
    CHECK(std::fabs(glm::dot(back, q)) > 0.99999f);
  }
}

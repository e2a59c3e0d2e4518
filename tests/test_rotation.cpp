// Rotation conversions: analytic values, round trips, the 6D convention.
#include <doctest/doctest.h>

#include <cmath>
#include <random>

#include "upe/rotation.hpp"

namespace {

glm::quat random_unit_quat(std::mt19937& rng) {
  std::normal_distribution<float> n(0.0f, 1.0f);
  return glm::normalize(glm::quat(n(rng), n(rng), n(rng), n(rng)));
}

float max_abs_diff(const glm::mat3& a, const glm::mat3& b) {
  float m = 0;
  for (int c = 0; c < 3; ++c)
    for (int r = 0; r < 3; ++r) m = std::max(m, std::abs(a[c][r] - b[c][r]));
  return m;
}

}  // namespace

TEST_CASE("rotation: 90 degrees about Z maps +X to +Y (column vectors, right-handed)") {
  const glm::quat q = upe::quat_from_axis_angle({0, 0, 1}, 1.5707963f);
  const glm::mat3 m = upe::quat_to_matrix(q);
  const glm::vec3 x = m * glm::vec3(1, 0, 0);
  CHECK(std::abs(x.x) < 1e-6f);
  CHECK(std::abs(x.y - 1.0f) < 1e-6f);
  CHECK(std::abs(x.z) < 1e-6f);
  // glm's own quaternion action agrees with our matrix.
  const glm::vec3 xq = q * glm::vec3(1, 0, 0);
  CHECK(std::abs(xq.y - 1.0f) < 1e-6f);
}

TEST_CASE("rotation: 6D of a known matrix is its first two columns") {
  // Rz(90): columns are (0,1,0), (-1,0,0), (0,0,1).
  const glm::mat3 m = upe::quat_to_matrix(upe::quat_from_axis_angle({0, 0, 1}, 1.5707963f));
  float r6[6];
  upe::matrix_to_6d(m, r6);
  const float expected[6] = {0, 1, 0, -1, 0, 0};
  for (int i = 0; i < 6; ++i) CHECK(std::abs(r6[i] - expected[i]) < 1e-6f);
}

TEST_CASE("rotation: Gram-Schmidt of a skewed, scaled 6D gives the documented matrix") {
  // a1 = (2,0,0) -> b1 = (1,0,0); a2 = (3,5,0) -> minus projection (3,0,0) -> (0,1,0); b3 = (0,0,1).
  const float r6[6] = {2, 0, 0, 3, 5, 0};
  const glm::mat3 m = upe::matrix_from_6d(r6);
  CHECK(max_abs_diff(m, glm::mat3(1.0f)) < 1e-7f);
  // Degenerate input falls back to identity, never NaN.
  const float zero[6] = {0, 0, 0, 1, 0, 0};
  CHECK(max_abs_diff(upe::matrix_from_6d(zero), glm::mat3(1.0f)) == 0.0f);
  const float parallel[6] = {1, 0, 0, 2, 0, 0};
  CHECK(max_abs_diff(upe::matrix_from_6d(parallel), glm::mat3(1.0f)) == 0.0f);
  const float nan6[6] = {NAN, 0, 0, 0, 1, 0};
  CHECK(max_abs_diff(upe::matrix_from_6d(nan6), glm::mat3(1.0f)) == 0.0f);
}

TEST_CASE("rotation: quat -> matrix -> quat and quat -> 6D -> quat round trip") {
  std::mt19937 rng(7);
  for (int i = 0; i < 2000; ++i) {
    glm::quat q = random_unit_quat(rng);
    if (q.w < 0) q = -q;
    const glm::quat back = upe::matrix_to_quat(upe::quat_to_matrix(q));
    float r6[6];
    upe::quat_to_6d(q, r6);
    const glm::quat from6 = upe::quat_from_6d(r6);
    // q and -q are the same rotation; matrix_to_quat returns w >= 0.
    const float d1 = std::min(glm::length(back - q), glm::length(back + q));
    const float d2 = std::min(glm::length(from6 - q), glm::length(from6 + q));
    CHECK(d1 < 2e-6f);
    CHECK(d2 < 2e-6f);
    CHECK(back.w >= 0.0f);
  }
}

TEST_CASE("rotation: matrix_to_quat is stable near 180 degrees (every Shepperd branch)") {
  const glm::vec3 axes[] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, glm::normalize(glm::vec3(1, 1, 1))};
  for (const glm::vec3& a : axes)
    for (float angle : {3.14159f, 3.0f, 0.001f}) {
      const glm::mat3 m = upe::quat_to_matrix(upe::quat_from_axis_angle(a, angle));
      const glm::mat3 back = upe::quat_to_matrix(upe::matrix_to_quat(m));
      CHECK(max_abs_diff(m, back) < 1e-5f);
    }
}

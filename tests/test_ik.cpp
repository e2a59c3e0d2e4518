// Gradient IK refiner: recovery of FK-generated targets, gradients against
// finite differences, weights, joint limits, errors, no allocation in run().
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <new>
#include <random>
#include <string>
#include <vector>

#include "allocation_counter.hpp"
#include "upe/fk.hpp"
#include "upe/ik/ik_refiner.hpp"
#include "upe/io/bvh.hpp"

namespace {

std::string data_path(const char* rel) { return std::string(UPE_TEST_DATA_DIR) + "/" + rel; }

struct Clip {
  upe::Skeleton skel;
  upe::Motion motion;
};

Clip load_clip(const char* file, bool end_sites) {
  Clip c;
  upe::BvhOptions opt;
  opt.keep_end_sites = end_sites;
  const upe::Status st = upe::read_bvh_file(data_path(file), opt, c.skel, c.motion);
  REQUIRE_MESSAGE(st.is_ok(), st.message());
  return c;
}

std::vector<glm::vec3> fk_positions(const upe::Skeleton& s, upe::Span<const glm::quat> local, const glm::vec3& root) {
  std::vector<glm::vec3> p(static_cast<std::size_t>(s.joint_count()));
  upe::FkJob job{&s, 1, local, upe::Span<const glm::vec3>(&root, 1), {}, p, {}};
  REQUIRE(job.run().is_ok());
  return p;
}

float max_distance(const std::vector<glm::vec3>& a, const std::vector<glm::vec3>& b) {
  float m = 0.0f;
  for (std::size_t i = 0; i < a.size(); ++i) m = std::max(m, glm::length(a[i] - b[i]));
  return m;
}

std::vector<glm::quat> random_rotations(std::size_t n, float max_angle, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::vector<glm::quat> q(n);
  for (auto& x : q) {
    glm::vec3 axis(u(rng), u(rng), u(rng));
    if (glm::length(axis) < 1e-3f) axis = {0, 1, 0};
    x = upe::quat_from_axis_angle(glm::normalize(axis), max_angle * std::fabs(u(rng)));
  }
  return q;
}

}  // namespace

TEST_CASE("ik: recovers FK targets of captured poses from the rest pose and from a warm start") {
  const Clip c = load_clip("bvh/mb2010_01_01.bvh", false);
  REQUIRE(c.skel.joint_count() == 31);
  upe::IkSettings settings;
  settings.max_iterations = 40;
  settings.tolerance = 1e-5f;
  upe::IkRefiner ik;
  REQUIRE(upe::IkRefiner::create(c.skel, settings, {}, {}, ik).is_ok());
  upe::IkContext ctx;
  REQUIRE(upe::IkContext::create(ik, ctx).is_ok());
  const std::size_t n = 31;
  std::vector<glm::quat> prev(c.skel.rest_rotations);
  for (int f = 1; f < c.motion.frame_count; f += 3) {
    const glm::vec3 root = c.motion.root_translations[static_cast<std::size_t>(f)];
    const std::vector<glm::vec3> targets = fk_positions(c.skel, c.motion.frame_rotations(f), root);
    // From the rest pose.
    std::vector<glm::quat> sol(c.skel.rest_rotations);
    glm::vec3 r = root;
    upe::IkResult res;
    REQUIRE(ik.run(ctx, targets, sol, r, &res).is_ok());
    CHECK(res.converged);
    CHECK(max_distance(fk_positions(c.skel, sol, r), targets) <= 1e-4f);
    // Warm start from the previous solution: converges in few steps.
    if (f > 1) {
      std::vector<glm::quat> warm(prev);
      upe::IkResult rw;
      REQUIRE(ik.run(ctx, targets, warm, r, &rw).is_ok());
      CHECK(rw.converged);
      CHECK(rw.iterations <= 4);
      CHECK(max_distance(fk_positions(c.skel, warm, r), targets) <= 1e-4f);
    }
    prev = sol;
  }
  (void)n;
}

TEST_CASE("ik: random rotations on every convention's skeleton, End Sites included") {
  const char* files[] = {"bvh/mb2010_01_01.bvh", "bvh/daz_acrnn_salsa_01.bvh", "bvh/m21_walk.bvh", "bvh/fair1_dab.bvh"};
  for (const char* file : files) {
    CAPTURE(file);
    const Clip c = load_clip(file, true);
    const std::size_t n = static_cast<std::size_t>(c.skel.joint_count());
    upe::IkSettings settings;
    settings.max_iterations = 60;
    settings.tolerance = 1e-5f;
    upe::IkRefiner ik;
    REQUIRE(upe::IkRefiner::create(c.skel, settings, {}, {}, ik).is_ok());
    upe::IkContext ctx;
    REQUIRE(upe::IkContext::create(ik, ctx).is_ok());
    for (unsigned seed = 1; seed <= 4; ++seed) {
      const std::vector<glm::quat> truth = random_rotations(n, 1.2f, seed);
      const glm::vec3 root(0.1f, 0.9f, -0.2f);
      const std::vector<glm::vec3> targets = fk_positions(c.skel, truth, root);
      std::vector<glm::quat> sol = random_rotations(n, 0.3f, seed + 100);  // a perturbed start
      glm::vec3 r = root;
      upe::IkResult res;
      REQUIRE(ik.run(ctx, targets, sol, r, &res).is_ok());
      CHECK(max_distance(fk_positions(c.skel, sol, r), targets) <= 1e-4f);
    }
  }
}

TEST_CASE("ik: root translation is solved when asked, kept otherwise") {
  const Clip c = load_clip("bvh/m21_walk.bvh", false);
  const glm::vec3 root = c.motion.root_translations[5];
  const std::vector<glm::vec3> targets = fk_positions(c.skel, c.motion.frame_rotations(5), root);
  for (bool solve_root : {false, true}) {
    upe::IkSettings settings;
    settings.max_iterations = 40;
    settings.solve_root_translation = solve_root;
    upe::IkRefiner ik;
    REQUIRE(upe::IkRefiner::create(c.skel, settings, {}, {}, ik).is_ok());
    upe::IkContext ctx;
    REQUIRE(upe::IkContext::create(ik, ctx).is_ok());
    std::vector<glm::quat> sol(c.motion.frame_rotations(4).begin(), c.motion.frame_rotations(4).end());
    glm::vec3 r = root + glm::vec3(0.05f, -0.03f, 0.02f);
    upe::IkResult res;
    REQUIRE(ik.run(ctx, targets, sol, r, &res).is_ok());
    if (solve_root) {
      CHECK(res.converged);
      CHECK(glm::length(r - root) <= 1e-4f);
    } else {
      CHECK(glm::length(r - (root + glm::vec3(0.05f, -0.03f, 0.02f))) == 0.0f);
      CHECK_FALSE(res.converged);  // the root itself is off by 6 cm
    }
  }
}

TEST_CASE("ik: analytic gradient matches central finite differences") {
  const Clip c = load_clip("bvh/max_131_01.bvh", true);
  const std::size_t n = static_cast<std::size_t>(c.skel.joint_count());
  std::vector<float> weights(n);
  for (std::size_t j = 0; j < n; ++j) weights[j] = 0.5f + 0.1f * static_cast<float>(j % 7);
  upe::IkRefiner ik;
  REQUIRE(upe::IkRefiner::create(c.skel, {}, weights, {}, ik).is_ok());
  upe::IkContext ctx;
  REQUIRE(upe::IkContext::create(ik, ctx).is_ok());
  const std::vector<glm::quat> at = random_rotations(n, 0.8f, 7);
  const std::vector<glm::vec3> targets = fk_positions(c.skel, random_rotations(n, 0.8f, 8), {0.2f, 1.0f, 0.1f});
  const glm::vec3 root(0.0f, 0.95f, 0.0f);
  std::vector<glm::vec3> grad(n);
  glm::vec3 grad_root;
  float e0 = 0.0f;
  REQUIRE(ik.gradient(ctx, targets, at, root, grad, &grad_root, &e0).is_ok());
  CHECK(e0 > 0.0f);
  // E in double from FK, to keep the finite differences clean.
  auto energy = [&](const std::vector<glm::quat>& q, const glm::vec3& rt) {
    const std::vector<glm::vec3> p = fk_positions(c.skel, q, rt);
    double e = 0.0;
    for (std::size_t j = 0; j < n; ++j) {
      const glm::dvec3 d = glm::dvec3(p[j]) - glm::dvec3(targets[j]);
      e += 0.5 * double(weights[j]) * double(weights[j]) * glm::dot(d, d);
    }
    return e;
  };
  const float h = 1e-3f;
  double max_abs = 0.0, max_err = 0.0;
  for (std::size_t j = 0; j < n; ++j)
    for (int a = 0; a < 3; ++a) {
      glm::vec3 axis(0.0f);
      axis[a] = 1.0f;
      std::vector<glm::quat> qp(at), qm(at);
      qp[j] = at[j] * upe::quat_from_axis_angle(axis, h);
      qm[j] = at[j] * upe::quat_from_axis_angle(axis, -h);
      const double fd = (energy(qp, root) - energy(qm, root)) / (2.0 * double(h));
      max_abs = std::max(max_abs, std::fabs(fd));
      max_err = std::max(max_err, std::fabs(fd - double(grad[j][a])));
    }
  CAPTURE(max_abs);
  CHECK(max_err <= 2e-3 * max_abs);
  for (int a = 0; a < 3; ++a) {
    glm::vec3 d(0.0f);
    d[a] = h;
    const double fd = (energy(at, root + d) - energy(at, root - d)) / (2.0 * double(h));
    CHECK(std::fabs(fd - double(grad_root[a])) <= 2e-3 * std::max(1.0, std::fabs(fd)));
  }
}

TEST_CASE("ik: weights decide which joints win on unreachable targets; weight 0 ignores a joint") {
  const Clip c = load_clip("bvh/mb2010_01_01.bvh", false);
  const std::size_t n = static_cast<std::size_t>(c.skel.joint_count());
  const int hand = c.skel.find("LeftHand");
  const int fingers = c.skel.find("LeftHandIndex1");
  REQUIRE(hand >= 0);
  REQUIRE(fingers >= 0);
  const glm::vec3 root = c.motion.root_translations[3];
  std::vector<glm::vec3> targets = fk_positions(c.skel, c.motion.frame_rotations(3), root);
  // Pull the left hand 20 cm away from where its arm can put it (the shoulder stays).
  targets[static_cast<std::size_t>(hand)] += glm::vec3(0.2f, 0.1f, 0.0f);
  auto hand_error = [&](const std::vector<float>& w) {
    upe::IkSettings settings;
    settings.max_iterations = 30;
    upe::IkRefiner ik;
    REQUIRE(upe::IkRefiner::create(c.skel, settings, w, {}, ik).is_ok());
    upe::IkContext ctx;
    REQUIRE(upe::IkContext::create(ik, ctx).is_ok());
    std::vector<glm::quat> sol(c.motion.frame_rotations(3).begin(), c.motion.frame_rotations(3).end());
    glm::vec3 r = root;
    REQUIRE(ik.run(ctx, targets, sol, r).is_ok());
    return glm::length(fk_positions(c.skel, sol, r)[static_cast<std::size_t>(hand)] -
                       targets[static_cast<std::size_t>(hand)]);
  };
  std::vector<float> w1(n, 1.0f);
  std::vector<float> w10 = upe::end_effector_weights(c.skel, 1.0f);
  w10[static_cast<std::size_t>(hand)] = 10.0f;
  const float e1 = hand_error(w1), e10 = hand_error(w10);
  CAPTURE(e1);
  CAPTURE(e10);
  CHECK(e10 < 0.5f * e1);
  // Weight 0 on the hand: its (unreachable) target is ignored, everything else is met exactly.
  std::vector<float> w0(n, 1.0f);
  w0[static_cast<std::size_t>(hand)] = 0.0f;
  for (std::size_t j = static_cast<std::size_t>(hand) + 1; j < n; ++j)
    if (c.skel.parents[j] >= hand) w0[j] = 0.0f;  // and the joints below it
  upe::IkRefiner ik;
  REQUIRE(upe::IkRefiner::create(c.skel, {}, w0, {}, ik).is_ok());
  upe::IkContext ctx;
  REQUIRE(upe::IkContext::create(ik, ctx).is_ok());
  std::vector<glm::quat> sol(c.skel.rest_rotations);
  glm::vec3 r = root;
  upe::IkResult res;
  REQUIRE(ik.run(ctx, targets, sol, r, &res).is_ok());
  CHECK(res.converged);
  CHECK(res.max_error <= 1e-4f);
  const std::vector<float> ee = upe::end_effector_weights(c.skel, 3.0f, 1.0f);
  CHECK(ee[static_cast<std::size_t>(c.skel.find("Head"))] == 3.0f);
  CHECK(ee[0] == 1.0f);
}

TEST_CASE("ik: euler helpers round-trip; limits are projections") {
  const glm::vec3 e(0.3f, -0.7f, 1.1f);
  const glm::vec3 back = upe::euler_xyz_from_quat(upe::quat_from_euler_xyz(e));
  CHECK(glm::length(back - e) < 1e-5f);
  const glm::quat rest = upe::quat_from_axis_angle({0, 0, 1}, 0.5f);
  const upe::IkJointLimit cone = upe::IkJointLimit::cone(0.25f);
  const glm::quat big = rest * upe::quat_from_axis_angle(glm::normalize(glm::vec3(1, 2, 0)), 1.0f);
  const glm::quat lim = upe::apply_joint_limit(cone, rest, big);
  CHECK(std::fabs(upe::quat_angle(glm::conjugate(rest) * lim) - 0.25f) < 1e-5f);
  const glm::quat small = rest * upe::quat_from_axis_angle({1, 0, 0}, 0.1f);
  const glm::quat same = upe::apply_joint_limit(cone, rest, small);
  CHECK(std::fabs(glm::dot(same, small)) > 0.999999f);
}

TEST_CASE("ik: joint limits are respected by the solution") {
  const Clip c = load_clip("bvh/mb2010_01_01.bvh", false);
  const std::size_t n = static_cast<std::size_t>(c.skel.joint_count());
  const glm::vec3 root = c.motion.root_translations[8];
  const std::vector<glm::vec3> targets = fk_positions(c.skel, c.motion.frame_rotations(8), root);
  SUBCASE("cone") {
    std::vector<upe::IkJointLimit> limits(n, upe::IkJointLimit::cone(0.2f));
    upe::IkSettings settings;
    settings.max_iterations = 30;
    upe::IkRefiner ik;
    REQUIRE(upe::IkRefiner::create(c.skel, settings, {}, limits, ik).is_ok());
    upe::IkContext ctx;
    REQUIRE(upe::IkContext::create(ik, ctx).is_ok());
    std::vector<glm::quat> sol(c.motion.frame_rotations(8).begin(), c.motion.frame_rotations(8).end());
    glm::vec3 r = root;
    upe::IkResult res;
    REQUIRE(ik.run(ctx, targets, sol, r, &res).is_ok());
    for (std::size_t j = 0; j < n; ++j)
      CHECK(upe::quat_angle(glm::conjugate(c.skel.rest_rotations[j]) * sol[j]) <= 0.2f + 1e-4f);
    CHECK(res.max_error < res.initial_max_error + 1e-6f);  // the start is projected too, then improved
  }
  SUBCASE("euler") {
    const glm::vec3 lo(-0.3f, -0.1f, -0.5f), hi(0.4f, 0.1f, 0.2f);
    std::vector<upe::IkJointLimit> limits(n, upe::IkJointLimit::euler(lo, hi));
    limits[0] = upe::IkJointLimit();  // root free
    upe::IkSettings settings;
    settings.max_iterations = 30;
    upe::IkRefiner ik;
    REQUIRE(upe::IkRefiner::create(c.skel, settings, {}, limits, ik).is_ok());
    upe::IkContext ctx;
    REQUIRE(upe::IkContext::create(ik, ctx).is_ok());
    std::vector<glm::quat> sol(c.skel.rest_rotations);
    glm::vec3 r = root;
    REQUIRE(ik.run(ctx, targets, sol, r).is_ok());
    for (std::size_t j = 1; j < n; ++j) {
      const glm::vec3 e = upe::euler_xyz_from_quat(glm::conjugate(c.skel.rest_rotations[j]) * sol[j]);
      CHECK(e.x >= lo.x - 1e-4f);
      CHECK(e.x <= hi.x + 1e-4f);
      CHECK(e.y >= lo.y - 1e-4f);
      CHECK(e.y <= hi.y + 1e-4f);
      CHECK(e.z >= lo.z - 1e-4f);
      CHECK(e.z <= hi.z + 1e-4f);
    }
  }
}

TEST_CASE("ik: bad inputs are errors, never NaN") {
  const Clip c = load_clip("bvh/m21_walk.bvh", false);
  const std::size_t n = static_cast<std::size_t>(c.skel.joint_count());
  upe::IkRefiner ik;
  REQUIRE(upe::IkRefiner::create(c.skel, {}, {}, {}, ik).is_ok());
  upe::IkContext ctx;
  REQUIRE(upe::IkContext::create(ik, ctx).is_ok());
  std::vector<glm::vec3> targets = fk_positions(c.skel, c.motion.frame_rotations(0), c.motion.root_translations[0]);
  std::vector<glm::quat> sol(c.skel.rest_rotations);
  glm::vec3 r = c.motion.root_translations[0];
  targets[4].y = std::nanf("");
  upe::Status st = ik.run(ctx, targets, sol, r);
  CHECK(st.code() == upe::ErrorCode::non_finite);
  CHECK(std::string(st.message()).find("joint 4") != std::string::npos);
  targets[4].y = 0.0f;
  std::vector<glm::quat> short_sol(n - 1);
  CHECK(ik.run(ctx, targets, short_sol, r).code() == upe::ErrorCode::size_mismatch);
  sol[2] = glm::quat(0, 0, 0, 0);
  CHECK(ik.run(ctx, targets, sol, r).code() == upe::ErrorCode::non_finite);
  std::vector<float> bad_w(n, 1.0f);
  bad_w[1] = -1.0f;
  upe::IkRefiner bad;
  CHECK(upe::IkRefiner::create(c.skel, {}, bad_w, {}, bad).code() == upe::ErrorCode::invalid_argument);
  upe::IkContext other;
  upe::IkRefiner small;
  upe::Skeleton two;
  two.add_joint("a", -1, {0, 0, 0});
  two.add_joint("b", 0, {0, 1, 0});
  REQUIRE(upe::IkRefiner::create(two, {}, {}, {}, small).is_ok());
  REQUIRE(upe::IkContext::create(small, other).is_ok());
  sol.assign(c.skel.rest_rotations.begin(), c.skel.rest_rotations.end());
  CHECK(ik.run(other, targets, sol, r).code() == upe::ErrorCode::size_mismatch);
}

TEST_CASE("ik: run() does not allocate") {
  const Clip c = load_clip("bvh/mb2010_01_01.bvh", true);
  std::vector<upe::IkJointLimit> limits(static_cast<std::size_t>(c.skel.joint_count()), upe::IkJointLimit::cone(2.0f));
  upe::IkRefiner ik;
  REQUIRE(upe::IkRefiner::create(c.skel, {}, {}, limits, ik).is_ok());
  upe::IkContext ctx;
  REQUIRE(upe::IkContext::create(ik, ctx).is_ok());
  const std::vector<glm::vec3> targets =
      fk_positions(c.skel, c.motion.frame_rotations(5), c.motion.root_translations[5]);
  std::vector<glm::quat> sol(c.skel.rest_rotations);
  std::vector<glm::vec3> grad(sol.size());
  glm::vec3 r = c.motion.root_translations[5];
  const long before = upe_test::allocation_count();
  upe::IkResult res;
  const upe::Status st = ik.run(ctx, targets, sol, r, &res);
  const upe::Status sg = ik.gradient(ctx, targets, sol, r, grad);
  const long after = upe_test::allocation_count();
  CHECK(st.is_ok());
  CHECK(sg.is_ok());
  CHECK(after == before);
}

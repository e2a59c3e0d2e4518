// Loaded models shared by several threads, each with its own context:
// results must equal a single-threaded run bit for bit (CI runs this under
// ThreadSanitizer too).
#include <doctest/doctest.h>

#include <string>
#include <thread>
#include <vector>

#include "upe/fk.hpp"
#include "upe/mlp/load_mlp.hpp"
#include "upe/retarget/retarget.hpp"
#include "upe/weights/read_file.hpp"

TEST_CASE("threads: a shared Mlp and skeleton give identical results on every thread") {
  std::vector<std::uint8_t> bytes;
  upe::WeightsFile file;
  REQUIRE(upe::read_file_bytes((std::string(UPE_TEST_DATA_DIR) + "/weights/mlp_bf16.upew").c_str(), bytes).is_ok());
  REQUIRE(upe::WeightsFile::parse(bytes, file).is_ok());
  upe::Mlp mlp_storage;
  REQUIRE(upe::load_mlp(file, "mlp", mlp_storage).is_ok());
  const upe::Mlp& mlp = mlp_storage;  // threads only ever see the const model

  upe::Skeleton skel_storage;
  for (int j = 0; j < 20; ++j) skel_storage.add_joint("j" + std::to_string(j), j - 1, {0.0f, 0.1f, 0.01f * float(j)});
  const upe::Skeleton& skel = skel_storage;

  constexpr int kFrames = 200, kThreads = 4;
  auto work = [&](std::vector<float>& out) {
    upe::MlpContext ctx;
    if (!upe::MlpContext::create(mlp, 1, ctx)) return;
    std::vector<glm::quat> local(20);
    std::vector<glm::vec3> world(20);
    std::vector<float> in(static_cast<std::size_t>(mlp.input_size())), y(static_cast<std::size_t>(mlp.output_size()));
    for (int f = 0; f < kFrames; ++f) {
      for (int j = 0; j < 20; ++j) local[std::size_t(j)] = upe::quat_from_axis_angle({0, 0, 1}, 0.01f * float(f + j));
      upe::FkJob fk;
      fk.skeleton = &skel;
      fk.local_rotations = local;
      fk.world_positions = world;
      if (!fk.run()) return;
      for (std::size_t i = 0; i < in.size(); ++i) in[i] = world[i / 3 + 1][static_cast<int>(i % 3)];
      if (!mlp.run(ctx, in, y)) return;
      out.insert(out.end(), y.begin(), y.end());
    }
  };

  std::vector<float> reference;
  work(reference);
  REQUIRE(reference.size() == std::size_t(kFrames) * std::size_t(mlp.output_size()));
  std::vector<std::vector<float>> results(kThreads);
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) threads.emplace_back(work, std::ref(results[std::size_t(t)]));
  for (std::thread& t : threads) t.join();
  for (const std::vector<float>& r : results) CHECK(r == reference);
}

TEST_CASE("threads: shared core and module, one RetargetContext per thread, identical results") {
  const std::string dir = std::string(UPE_TEST_DATA_DIR) + "/../../models/";
  upe::CoreModel core_storage;
  upe::TopologyModel module_storage;
  REQUIRE(upe::CoreModel::load_file((dir + "core_bf16.upew").c_str(), core_storage).is_ok());
  REQUIRE(upe::TopologyModel::load_file((dir + "m21_bf16.upew").c_str(), core_storage, module_storage).is_ok());
  const upe::CoreModel& core = core_storage;
  const upe::TopologyModel& module = module_storage;
  const std::size_t n = static_cast<std::size_t>(module.joint_count());

  constexpr int kFrames = 12, kThreads = 3;
  auto work = [&](std::vector<float>& out) {
    upe::RetargetOptions options;
    options.ik.max_iterations = 3;
    upe::RetargetContext ctx;
    if (!upe::RetargetContext::create(core, &module, &module, 1, options, ctx)) return;
    std::vector<glm::quat> pose(n), result(n);
    std::vector<glm::vec3> root(1), result_root(1);
    for (int f = 0; f < kFrames; ++f) {
      for (std::size_t j = 0; j < n; ++j)
        pose[j] = upe::quat_from_axis_angle(glm::normalize(glm::vec3(1.0f, float(j % 3), 0.5f)), 0.05f * float(f));
      root[0] = glm::vec3(0.03f * float(f), 0.9f, 0.0f);
      if (!ctx.retarget(pose, root, result, result_root, 1)) return;
      for (const glm::quat& q : result) out.insert(out.end(), {q.w, q.x, q.y, q.z});
      out.insert(out.end(), {result_root[0].x, result_root[0].y, result_root[0].z});
    }
  };
  std::vector<float> reference;
  work(reference);
  REQUIRE(reference.size() == std::size_t(kFrames) * (4 * n + 3));
  std::vector<std::vector<float>> results(kThreads);
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) threads.emplace_back(work, std::ref(results[std::size_t(t)]));
  for (std::thread& t : threads) t.join();
  for (const std::vector<float>& r : results) CHECK(r == reference);
}

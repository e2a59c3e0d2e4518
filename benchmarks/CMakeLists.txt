find_package(benchmark REQUIRED)

add_executable(upe_bench bench_mlp.cpp bench_fk.cpp)
target_link_libraries(upe_bench PRIVATE upe::upe benchmark::benchmark_main)
upe_internal_target(upe_bench)

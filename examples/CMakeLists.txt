add_executable(upe_fk_mlp_demo fk_mlp_demo.cpp)
target_link_libraries(upe_fk_mlp_demo PRIVATE upe::upe)
upe_internal_target(upe_fk_mlp_demo)

add_executable(upe_readme_usage readme_usage.cpp)
target_link_libraries(upe_readme_usage PRIVATE upe::upe)
upe_internal_target(upe_readme_usage)
if(UPE_BUILD_TESTS)
  add_test(NAME readme_usage COMMAND upe_readme_usage ${PROJECT_SOURCE_DIR}/tests/data/bvh/m21_walk.bvh
                                     ${PROJECT_SOURCE_DIR}/tests/data/weights/mlp_f16.upew)
  add_test(NAME fk_mlp_demo COMMAND upe_fk_mlp_demo ${PROJECT_SOURCE_DIR}/tests/data/bvh/max_131_01.bvh
                                    ${PROJECT_SOURCE_DIR}/tests/data/weights/mlp_f32.upew)
endif()

# Retargeting (issue 4): upe-retarget and upe-eval.
add_executable(upe_retarget upe_retarget.cpp)
target_link_libraries(upe_retarget PRIVATE upe::upe)
set_target_properties(upe_retarget PROPERTIES OUTPUT_NAME upe-retarget)
upe_internal_target(upe_retarget)
add_executable(upe_eval upe_eval.cpp)
target_link_libraries(upe_eval PRIVATE upe::upe)
set_target_properties(upe_eval PROPERTIES OUTPUT_NAME upe-eval)
upe_internal_target(upe_eval)

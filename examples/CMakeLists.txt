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

# upe-inspect: the conventions read from a motion file, as JSON (the reader parity test compares it with Python).
add_executable(upe_inspect upe_inspect.cpp)
target_link_libraries(upe_inspect PRIVATE upe::upe)
set_target_properties(upe_inspect PROPERTIES OUTPUT_NAME upe-inspect)
upe_internal_target(upe_inspect)

# Retargeting (issue 4): upe-retarget and upe-eval.
# glTF targets/outputs need tinygltf (Debian libtinygltf-dev: header + shared library); the skin reader
# is tests/gltf_skeleton.hpp (shared with the tests). Without it upe-retarget handles BVH only.
find_package(TinyGLTF QUIET)
add_executable(upe_retarget upe_retarget.cpp)
target_link_libraries(upe_retarget PRIVATE upe::upe)
set_target_properties(upe_retarget PROPERTIES OUTPUT_NAME upe-retarget)
upe_internal_target(upe_retarget)
if(TinyGLTF_FOUND)
  target_link_libraries(upe_retarget PRIVATE TinyGLTF::TinyGLTF)
  target_compile_definitions(upe_retarget PRIVATE UPE_WITH_GLTF=1)
else()
  message(STATUS "tinygltf not found: upe-retarget is built without glTF support")
  target_compile_definitions(upe_retarget PRIVATE UPE_WITH_GLTF=0)
endif()
add_executable(upe_eval upe_eval.cpp)
target_link_libraries(upe_eval PRIVATE upe::upe)
set_target_properties(upe_eval PROPERTIES OUTPUT_NAME upe-eval)
upe_internal_target(upe_eval)
# The demo's retarget as a test when the trained models are there at configure time (models/ is filled by
# training/train_all.sh): the shipped CMU walk onto CesiumMan (glTF, mapped by name) and onto the m21 rig.
if(UPE_BUILD_TESTS AND EXISTS ${PROJECT_SOURCE_DIR}/models/cmu_mb_bf16.upew)
  add_test(NAME upe_retarget_gltf
           COMMAND upe_retarget ${PROJECT_SOURCE_DIR}/examples/data/cmu_mb_walk_02_01.bvh --start 1 --step 4
                   --frames 30 --to ${PROJECT_SOURCE_DIR}/tests/data/gltf/CesiumMan.glb
                   --map-file ${PROJECT_SOURCE_DIR}/examples/data/CesiumMan.map -o upe_retarget_test.glb
                   --sheet upe_retarget_test.png --models ${PROJECT_SOURCE_DIR}/models)
  # A quadruped (Fox.glb's walk as a BVH) is refused both ways with a clear error, never retargeted.
  add_test(NAME upe_retarget_refuses_a_quadruped_source
           COMMAND upe_retarget ${PROJECT_SOURCE_DIR}/tests/data/bvh/fox_walk.bvh --to
                   ${PROJECT_SOURCE_DIR}/tests/data/bvh/m21_walk.bvh -o upe_retarget_fox.bvh --models
                   ${PROJECT_SOURCE_DIR}/models)
  add_test(NAME upe_retarget_refuses_a_quadruped_target
           COMMAND upe_retarget ${PROJECT_SOURCE_DIR}/tests/data/bvh/m21_walk.bvh --to
                   ${PROJECT_SOURCE_DIR}/tests/data/bvh/fox_walk.bvh -o upe_retarget_fox.bvh --models
                   ${PROJECT_SOURCE_DIR}/models)
  set_tests_properties(upe_retarget_refuses_a_quadruped_source upe_retarget_refuses_a_quadruped_target
                       PROPERTIES PASS_REGULAR_EXPRESSION "no module for this skeleton.*map_humanoid: (not a biped|no arms)")
  add_test(NAME upe_retarget_bvh
           COMMAND upe_retarget ${PROJECT_SOURCE_DIR}/examples/data/cmu_mb_walk_02_01.bvh --start 1 --step 4
                   --frames 30 --to ${PROJECT_SOURCE_DIR}/tests/data/bvh/m21_walk.bvh -o upe_retarget_test.bvh
                   --models ${PROJECT_SOURCE_DIR}/models)
endif()

add_executable(upe_fk_mlp_demo fk_mlp_demo.cpp)
target_link_libraries(upe_fk_mlp_demo PRIVATE upe::upe)
upe_internal_target(upe_fk_mlp_demo)

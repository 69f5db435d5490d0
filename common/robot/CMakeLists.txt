# libtether_robot: URDF -> KDL chain, limits, FK, per-link poses (robot_model), the URDF's
# collision shapes as FCL objects and the distances the servo limits on (collision_checker), the
# robot TOML (robot_description).
add_library(tether_robot robot_model.cpp collision_checker.cpp primitive_distance.cpp robot_description.cpp)
target_include_directories(tether_robot PUBLIC ${PROJECT_SOURCE_DIR} ${orocos_kdl_INCLUDE_DIRS})
target_include_directories(tether_robot SYSTEM PUBLIC ${urdfdom_INCLUDE_DIRS})
target_link_libraries(tether_robot PUBLIC tether_common ${orocos_kdl_LIBRARIES} ${urdfdom_LIBRARIES} fcl)

# libtether_common: clocks, frames, config, channel table, validation, node runtime, stats.
add_library(tether_common
  channels.cpp
  cli.cpp
  data_dir.cpp
  clock.cpp
  config.cpp
  fingerprint_lock.cpp
  calibration_record.cpp
  frames.cpp
  node.cpp
  runtime.cpp
  stats.cpp
  validate.cpp
  decode.cpp
  bus_filter.cpp
  hmac_sha256.cpp
  seal.cpp)
target_include_directories(tether_common PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tether_common PUBLIC
  tether_lcmtypes PkgConfig::LCM Eigen3::Eigen tomlplusplus::tomlplusplus CLI11::CLI11
  nlohmann_json::nlohmann_json Threads::Threads PkgConfig::SODIUM PkgConfig::LIBCRYPTO)
target_compile_definitions(tether_common PRIVATE TETHER_GIT_DESCRIBE="${TETHER_GIT_DESCRIBE}")

# libtether_robot: URDF -> KDL chain, limits, FK, FCL collision shapes (common/robot_model);
# the dexterous hand (common/hand_model) and the human hand model it is driven by (common/human_hand).
add_library(tether_robot robot_model.cpp collision_checker.cpp hand_model.cpp human_hand.cpp glove_calibration.cpp)
target_include_directories(tether_robot PUBLIC ${PROJECT_SOURCE_DIR} ${orocos_kdl_INCLUDE_DIRS})
target_include_directories(tether_robot SYSTEM PUBLIC ${urdfdom_INCLUDE_DIRS})
target_link_libraries(tether_robot PUBLIC tether_common ${orocos_kdl_LIBRARIES} ${urdfdom_LIBRARIES} fcl)

# The dexterous hand in MuJoCo (tether-hand-sim's core).
add_library(tether_hand_sim hand_sim.cpp)
target_include_directories(tether_hand_sim PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tether_hand_sim PUBLIC tether_common mujoco::mujoco)

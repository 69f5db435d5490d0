# tether-hand-sim: the dexterous hand in MuJoCo following TETHER_HAND_TARGET -> TETHER_HAND_STATE.
add_library(tether_hand_sim_node hand_sim_node.cpp)
target_link_libraries(tether_hand_sim_node PUBLIC tether_hand_sim)
add_executable(tether-hand-sim main.cpp)
target_link_libraries(tether-hand-sim PRIVATE tether_hand_sim_node)

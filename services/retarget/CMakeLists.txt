# tether-retarget: a tracked human hand (TETHER_HAND) -> a dexterous robot hand's joint target
# (TETHER_HAND_TARGET), by task-space optimization (NLopt SLSQP, FCL self-collision).
add_library(tether_retarget hand_features.cpp retargeter.cpp)
target_link_libraries(tether_retarget PUBLIC tether_common tether_hand tether_nlopt)
target_sources(tether_retarget PRIVATE retarget_core.cpp retarget_node.cpp)
add_executable(tether-retarget main.cpp)
target_link_libraries(tether-retarget PRIVATE tether_retarget)

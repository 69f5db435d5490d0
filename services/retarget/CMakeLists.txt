# tether-retarget: a tracked human hand (TETHER_HAND) -> a dexterous robot hand's joint target
# (TETHER_HAND_TARGET), by task-space optimization (NLopt SLSQP, FCL self-collision).
add_library(tether_retarget hand_features.cpp retargeter.cpp)
target_link_libraries(tether_retarget PUBLIC tether_common tether_robot tether_nlopt)

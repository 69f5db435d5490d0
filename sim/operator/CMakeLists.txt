add_library(tether_operator scripted_operator.cpp device_conventions.cpp rehearsal_operator.cpp hand_poses.cpp hand_operator.cpp)
# tether_calibrate (tools/calibrate): the rehearsal plan the simulated person follows.
# hand_poses: the human hand model (tether_hand) and NLopt for the solved pinch poses.
target_link_libraries(tether_operator PUBLIC tether_common tether_calibrate tether_hand tether_nlopt)

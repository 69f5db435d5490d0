# libtether_hand: the dexterous robot hand (hand_model, its fingers as KDL chains from the URDF),
# the 21-keypoint human hand (human_hand) and per-user glove calibrations (glove_calibration).
add_library(tether_hand hand_model.cpp human_hand.cpp glove_calibration.cpp)
target_link_libraries(tether_hand PUBLIC tether_robot)

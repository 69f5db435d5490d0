# The learned policy as a leader, and what the dataset/train/eval tools share with it: the
# observation/action definitions, the experiment card and the checkpoint backends.
add_library(tether_policy observation.cpp experiment_card.cpp mlp_weights.cpp policy_model.cpp policy.cpp policy_node.cpp)
target_link_libraries(tether_policy PUBLIC tether_common tether_robot tether_mapper ${OpenCV_LIBS})
target_include_directories(tether_policy SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
add_executable(tether-policy main.cpp)
target_link_libraries(tether-policy PRIVATE tether_policy)

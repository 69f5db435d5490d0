# tether-leader: a mechanical leader arm of the follower's morphology -> TETHER_JOINT_TARGET.
add_library(tether_leader leader_mapper.cpp leader_node.cpp)
target_link_libraries(tether_leader PUBLIC tether_common)
add_executable(tether-leader main.cpp)
target_link_libraries(tether-leader PRIVATE tether_leader)

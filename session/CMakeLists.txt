# The whole loop in one process (lockstep): composes the services' nodes over the simulator, so it
# sits above services/ and sim/, below the tools and tests that run sessions.
add_library(tether_session lockstep_session.cpp demo_perturbation.cpp step_rig.cpp twin_rig.cpp deadman_operator.cpp planned_motion_rig.cpp)
target_link_libraries(tether_session PUBLIC tether_follower_sim_node tether_authority_node tether_mapper_node
                      tether_servo_node tether_device_sim_node tether_logger tether_clock_service tether_planner_node)

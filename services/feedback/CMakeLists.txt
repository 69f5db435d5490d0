add_library(tether_feedback feedback.cpp feedback_node.cpp)
target_link_libraries(tether_feedback PUBLIC tether_authority)
add_executable(tether-feedback main.cpp)
target_link_libraries(tether-feedback PRIVATE tether_feedback)

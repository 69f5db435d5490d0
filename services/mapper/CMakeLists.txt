add_library(tether_mapper mapper.cpp)
target_link_libraries(tether_mapper PUBLIC tether_common)

# Offline and operator programs, one folder each, one binary each: tether-<tool>.
function(tether_tool name)
  add_executable(tether-${name} ${ARGN})
  target_link_libraries(tether-${name} PRIVATE tether_common)
endfunction()

tether_tool(fingerprints fingerprints/main.cpp)
tether_tool(bus-check bus_check/main.cpp)

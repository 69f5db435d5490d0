# The build tree mirrors the install layout, so binaries find their data one way in both
# (common/data_dir.hpp):
#   <tree>/bin/tether-*           every shipped binary (CMAKE_RUNTIME_OUTPUT_DIRECTORY)
#   <tree>/share/tether/sim/models, sim/scenes, deploy   robot models, scenes, configs, drills
#   <tree>/share/tether/java/tether_lcmtypes.jar          the types lcm-spy loads
#   <tree>/share/tether/webxr     the WebXR page tether-device-webxr serves (services/device_webxr/www)
# In the build tree share/tether/ holds links to the source folders; `cmake --install` copies.
# Benchmarks (tether-bench-*) and the test suite stay in the build tree: they read the tests'
# fixtures and are not part of an installed Tether.

set(TETHER_DATA_FOLDERS sim/models sim/scenes deploy)

function(tether_link_build_data)
  foreach(folder ${TETHER_DATA_FOLDERS})
    get_filename_component(parent ${PROJECT_BINARY_DIR}/share/tether/${folder} DIRECTORY)
    file(MAKE_DIRECTORY ${parent})
    file(CREATE_LINK ${PROJECT_SOURCE_DIR}/${folder} ${PROJECT_BINARY_DIR}/share/tether/${folder} SYMBOLIC)
  endforeach()
  file(CREATE_LINK ${PROJECT_SOURCE_DIR}/services/device_webxr/www ${PROJECT_BINARY_DIR}/share/tether/webxr SYMBOLIC)
endfunction()

# Every executable target defined under the given folders, recursively.
function(tether_collect_executables out)
  set(found)
  foreach(dir ${ARGN})
    get_property(targets DIRECTORY ${dir} PROPERTY BUILDSYSTEM_TARGETS)
    foreach(t ${targets})
      get_target_property(type ${t} TYPE)
      if(type STREQUAL "EXECUTABLE")
        list(APPEND found ${t})
      endif()
    endforeach()
    get_property(subdirs DIRECTORY ${dir} PROPERTY SUBDIRECTORIES)
    if(subdirs)
      tether_collect_executables(below ${subdirs})
      list(APPEND found ${below})
    endif()
  endforeach()
  set(${out} ${found} PARENT_SCOPE)
endfunction()

function(tether_install)
  tether_collect_executables(all ${PROJECT_SOURCE_DIR}/common ${PROJECT_SOURCE_DIR}/sim
                             ${PROJECT_SOURCE_DIR}/services ${PROJECT_SOURCE_DIR}/tools)
  set(shipped)
  foreach(t ${all})
    if(NOT t MATCHES "^tether-bench-")
      list(APPEND shipped ${t})
    endif()
  endforeach()
  install(TARGETS ${shipped} RUNTIME DESTINATION bin)
  install(DIRECTORY sim/models sim/scenes DESTINATION share/tether/sim
          PATTERN "*.py" EXCLUDE PATTERN "__pycache__" EXCLUDE)
  # deploy/: the configs, deploy files, drills, device maps and cards; not the build scripts.
  install(DIRECTORY deploy DESTINATION share/tether
          FILES_MATCHING PATTERN "*.toml" PATTERN "*.json" PATTERN "*.md")
  install(DIRECTORY services/device_webxr/www/ DESTINATION share/tether/webxr)
  if(TARGET tether_lcmtypes_jar)
    install(FILES ${PROJECT_BINARY_DIR}/lcmtypes/tether_lcmtypes.jar DESTINATION share/tether/java OPTIONAL)
  endif()
  install(FILES LICENSE README.md DESTINATION share/doc/tether)
  set(TETHER_SHIPPED_BINARIES ${shipped} PARENT_SCOPE)
endfunction()

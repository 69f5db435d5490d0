# Tests: unit (cores and common/), runtime (lockstep and processes), deploy (lcm-spy, bus).
# Every test that needs a bus uses its own UDP port with ttl=0 (tests/support/test_bus.hpp);
# deploy/run-tests runs ctest inside a private network namespace with only loopback.
# Test programs stay in build/tests (bin/ is what an install ships).
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
find_package(GTest REQUIRED)
include(GoogleTest)

add_executable(tether-test-pingpong support/pingpong_main.cpp)
target_link_libraries(tether-test-pingpong PRIVATE tether_common)

# The suite's bus key: every service a test starts seals with it (TETHER_BUS_KEY, set on every
# test below). Made once per build tree, mode 0600 as the services demand; not a secret.
set(TETHER_TEST_BUS_KEY ${PROJECT_BINARY_DIR}/test-bus.key)
if(NOT EXISTS ${TETHER_TEST_BUS_KEY})
  string(RANDOM LENGTH 64 ALPHABET 0123456789abcdef test_key_hex)
  file(WRITE ${TETHER_TEST_BUS_KEY} "# the test suite's bus key (tests/CMakeLists.txt)\n1 ${test_key_hex}\n")
endif()
file(CHMOD ${TETHER_TEST_BUS_KEY} PERMISSIONS OWNER_READ OWNER_WRITE)

# tether_gtest(NAME LABEL SOURCES...): LABEL is the ctest label of every test in it
# (unit, lockstep, process, deploy: docs/testing.md says what each means and costs).
function(tether_gtest name label)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE tether_common GTest::gtest_main)
  # Paths are found at run time (support/paths.hpp), not compiled in: a clone elsewhere reuses the objects.
  target_compile_options(${name} PRIVATE -include ${CMAKE_CURRENT_SOURCE_DIR}/support/paths.hpp)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 30 PROPERTIES TIMEOUT 120 LABELS ${label}
                       ENVIRONMENT "TETHER_BUS_KEY=${TETHER_TEST_BUS_KEY}")
endfunction()

tether_gtest(test_common unit unit/test_frames.cpp unit/test_config.cpp unit/test_stats.cpp
             unit/test_decode.cpp unit/test_schema.cpp unit/test_seal.cpp unit/test_bus_filter.cpp
             unit/test_udpm_bus.cpp unit/test_inprocess_bus.cpp unit/test_clock_offset.cpp
             unit/test_host_clocks.cpp)
tether_gtest(test_runtime process runtime/test_lockstep.cpp runtime/test_processes.cpp)
add_dependencies(test_runtime tether-test-pingpong)

# The lock as CI sees it: the shipped tool against the committed file.
add_test(NAME schema.fingerprints_match_lock
         COMMAND tether-fingerprints --check ${PROJECT_SOURCE_DIR}/lcmtypes/fingerprints.lock)

add_test(NAME deploy.lcm_spy_loads_tether_types
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/deploy/test_lcm_spy.sh ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR})
set_tests_properties(deploy.lcm_spy_loads_tether_types PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 90)
add_test(NAME deploy.bus_check COMMAND ${PROJECT_SOURCE_DIR}/deploy/bus-check --lcm-url "udpm://239.255.76.67:7699?ttl=0")
set_tests_properties(deploy.bus_check PROPERTIES ENVIRONMENT "TETHER_BUILD_DIR=${PROJECT_BINARY_DIR}"
                     PASS_REGULAR_EXPRESSION "200/200 messages came back")

# Robot models: one generator writes URDF and MJCF; KDL and MuJoCo must agree.
tether_gtest(test_sim unit sim/test_robot_models.cpp sim/test_follower.cpp sim/test_collision.cpp
             sim/test_primitive_distance.cpp)
target_link_libraries(test_sim PRIVATE tether_follower)
add_test(NAME sim.robot_files_are_generated_and_current
         COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/sim/models/generate_robots.py --check)
tether_gtest(test_render unit sim/test_render.cpp)
target_link_libraries(test_render PRIVATE tether_follower tether_render)
tether_gtest(test_follower_node process sim/test_follower_node.cpp)
target_link_libraries(test_follower_node PRIVATE tether_follower_sim_node)
add_dependencies(test_follower_node tether-follower-sim)
tether_gtest(test_services unit services/test_authority.cpp services/test_mapper.cpp services/test_servo.cpp
             services/test_feedback.cpp services/test_device_sim.cpp services/test_logger.cpp services/test_servo_node.cpp
             services/test_servo_stages.cpp services/test_clock.cpp)
target_link_libraries(test_services PRIVATE tether_authority tether_mapper tether_servo tether_servo_node tether_feedback
                      tether_device_sim_node tether_logger tether_authority_node tether_clock_service)

# End to end: the whole loop in lockstep.
tether_gtest(test_e2e lockstep e2e/test_lockstep_session.cpp e2e/test_demo_perturbation.cpp e2e/test_event_driven.cpp
             e2e/test_two_host_session.cpp)
target_link_libraries(test_e2e PRIVATE tether_session tether_audit tether_latency)

# The same session as separate processes over UDP: the follower moves and the cube is placed.
add_test(NAME e2e.process_session_places_the_cube
         COMMAND ${PROJECT_SOURCE_DIR}/deploy/session.sh --episodes 1 --seed 3 --no-cameras
                 --lcm-url "udpm://239.255.76.67:7702?ttl=0" --log-dir ${PROJECT_BINARY_DIR}/test-artifacts/process-session)
set_tests_properties(e2e.process_session_places_the_cube PROPERTIES TIMEOUT 150
                     ENVIRONMENT "TETHER_BUILD_DIR=${PROJECT_BINARY_DIR}" PASS_REGULAR_EXPRESSION "episodes: 1/1 succeeded"
                     FIXTURES_SETUP process_session_log)
# That episode ends with the planned return home (tether-episode --home): recorded inside the
# episode, labelled by TETHER_PLAN, and accepted by tether-audit (no blocker: the device samples
# the mapper did not map while the planner led are not an inconsistency).
add_test(NAME e2e.process_session_planned_home_is_recorded_and_audited
         COMMAND /bin/sh -c "${PROJECT_BINARY_DIR}/bin/tether-audit \"$(ls -d ${PROJECT_BINARY_DIR}/test-artifacts/process-session/episodes/*/ | tail -1)\""
         )
set_tests_properties(e2e.process_session_planned_home_is_recorded_and_audited PROPERTIES TIMEOUT 60 LABELS process
                     FIXTURES_REQUIRED process_session_log
                     PASS_REGULAR_EXPRESSION "1 planned motion segment.*no blockers" FAIL_REGULAR_EXPRESSION "BLOCKER")

# Bring your own robot: a third arm (tests/robots) imported, checked, faults planted, run in lockstep.
tether_gtest(test_robot_import unit robot/test_robot_import.cpp)
target_link_libraries(test_robot_import PRIVATE tether_robot_tools)
tether_gtest(test_robot_session lockstep robot/test_robot_session.cpp)
target_link_libraries(test_robot_session PRIVATE tether_robot_tools tether_session)

# The two commands a user types for a new arm: import (which checks), then the commissioning
# ladder on it (a lockstep collection, calibration, checks, drills, dataset).
add_test(NAME robot.import_then_commission
         COMMAND /bin/sh -c "rm -rf robot-cli && ${PROJECT_BINARY_DIR}/bin/tether-robot import ${CMAKE_CURRENT_SOURCE_DIR}/robots/armx/armx.urdf --out robot-cli/armx && ${PROJECT_BINARY_DIR}/bin/tether-commission --robot robot-cli/armx --out robot-cli/commission"
         WORKING_DIRECTORY ${PROJECT_BINARY_DIR}/test-artifacts)
set_tests_properties(robot.import_then_commission PROPERTIES TIMEOUT 300
                     PASS_REGULAR_EXPRESSION "PASS: .*armx.*commission: PASS" FAIL_REGULAR_EXPRESSION "FAIL |NO-GO \\(")
tether_gtest(test_commission lockstep robot/test_commission.cpp robot/test_twin.cpp)
target_link_libraries(test_commission PRIVATE tether_commission tether_robot_tools tether_session)
add_dependencies(test_commission tether-commission)

tether_gtest(test_logger_process process services/test_logger_process.cpp)
add_dependencies(test_logger_process tether-logger)

tether_gtest(test_tools unit tools/test_latency.cpp tools/test_audit.cpp tools/test_review.cpp)
target_link_libraries(test_tools PRIVATE tether_latency tether_plot tether_audit tether_session tether_review)

# The supervisor: its core with events and time, and the real thing with real services.
tether_gtest(test_supervisor unit supervisor/test_supervisor_core.cpp)
target_link_libraries(test_supervisor PRIVATE tether_supervisor)
tether_gtest(test_supervisor_process process supervisor/test_supervisor_process.cpp)
add_dependencies(test_supervisor_process tether-supervisor tether-follower-sim tether-authority tether-mapper tether-servo
                 tether-device-sim)

# Fault drills: the runner and judge, and every shipped scenario in lockstep (one test each).
tether_gtest(test_fault lockstep fault/test_fault.cpp)
target_link_libraries(test_fault PRIVATE tether_fault)
file(GLOB TETHER_FAULT_SCENARIOS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/deploy/faults/*.toml)
foreach(scenario ${TETHER_FAULT_SCENARIOS})
  get_filename_component(name ${scenario} NAME_WE)
  add_test(NAME fault.${name} COMMAND tether-fault run ${scenario})
  set_tests_properties(fault.${name} PROPERTIES TIMEOUT 120)
endforeach()
# The same drill live, under the supervisor (timing-sensitive: runs alone).
add_test(NAME fault.authority_drill_live
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/deploy/test_live_drill.sh ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR} 7713)
set_tests_properties(fault.authority_drill_live PROPERTIES TIMEOUT 120 RUN_SERIAL TRUE PASS_REGULAR_EXPRESSION "live drill: PASS")
# tether-keys, and what a service and the supervisor do with a bad key file.
add_test(NAME deploy.bus_keys COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/deploy/test_keys.sh ${PROJECT_BINARY_DIR})
set_tests_properties(deploy.bus_keys PROPERTIES TIMEOUT 60 PASS_REGULAR_EXPRESSION "keys: PASS")
# The forgery drills live (plain and wrong-key commands, a 20k msg/s bad-MAC flood, a recording
# replayed with lcm-logplayer), against one supervised loop sealed with the suite's key.
add_test(NAME fault.forgery_drills_live
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/deploy/test_live_forgeries.sh ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR} 7723)
set_tests_properties(fault.forgery_drills_live PROPERTIES TIMEOUT 150 RUN_SERIAL TRUE PASS_REGULAR_EXPRESSION "live forgeries: PASS")
# The copied-lease, replay-onto-bus and constant-delay drills live, against one supervised loop.
add_test(NAME fault.impostor_drills_live
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/deploy/test_live_impostors.sh ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR} 7721)
set_tests_properties(fault.impostor_drills_live PROPERTIES TIMEOUT 180 RUN_SERIAL TRUE PASS_REGULAR_EXPRESSION "live impostors: PASS")

# Replay tests: lcm-logplayer into live services, against tests/fixtures/replay.
tether_gtest(test_replay process replay/test_replay.cpp)
target_link_libraries(test_replay PRIVATE tether_replay)
add_dependencies(test_replay tether-authority tether-mapper tether-servo)

# The learned-policy cycle (issue 7): features, checkpoints (incl. the ONNX fixture), the policy
# core, datasets (HDF5 read back by h5py), the policy node in lockstep, and the whole cycle small.
tether_gtest(test_policy unit policy/test_policy_core.cpp policy/test_dataset.cpp)
target_link_libraries(test_policy PRIVATE tether_policy tether_dataset tether_eval)
# The LibTorch learner and its exported MLP (trains small networks: a few seconds).
tether_gtest(test_torch_mlp unit policy/test_torch_mlp.cpp)
target_link_libraries(test_torch_mlp PRIVATE tether_torch_mlp)
tether_gtest(test_policy_loop lockstep policy/test_policy_lockstep.cpp policy/test_cycle.cpp)
target_link_libraries(test_policy_loop PRIVATE tether_eval tether_train)
# The ONNX fixture's script still produces the committed fixture (same seed, same outputs).
add_test(NAME policy.onnx_fixture_script_reproduces_the_fixture
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/policy/test_onnx_fixture.sh ${PROJECT_SOURCE_DIR})
set_tests_properties(policy.onnx_fixture_script_reproduces_the_fixture PROPERTIES TIMEOUT 120)
# tether-policy as a process under the supervisor (deploy/evaluate.toml), armed by tether-episode --ack.
add_test(NAME policy.live_evaluate_deploy
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/deploy/test_live_policy.sh ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR} 7714)
set_tests_properties(policy.live_evaluate_deploy PROPERTIES TIMEOUT 90 RUN_SERIAL TRUE PASS_REGULAR_EXPRESSION "live policy: PASS")

# Calibration rehearsal (issue 6): synthetic devices with each classic mistake, the fit's accuracy.
tether_gtest(test_calibrate unit calibrate/test_calibration_fit.cpp calibrate/test_mapper_calibration.cpp)
target_link_libraries(test_calibrate PRIVATE tether_calibrate tether_operator tether_mapper_node)
tether_gtest(test_calibrate_lockstep lockstep calibrate/test_calibrate_lockstep.cpp)
target_link_libraries(test_calibrate_lockstep PRIVATE tether_calibrate_node tether_session)
# The rehearsal as processes under the supervisor (device-sim restarted through its socket).
add_test(NAME calibrate.live_rehearsal_deploy
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/deploy/test_calibrate_live.sh ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR} 7715)
set_tests_properties(calibrate.live_rehearsal_deploy PROPERTIES TIMEOUT 180 PASS_REGULAR_EXPRESSION "live calibration: PASS")

# Input devices (issue 11): evdev streams through files and pipes, and the gamepad in the loop.
tether_gtest(test_devices process devices/test_evdev.cpp devices/test_keyboard_device.cpp devices/test_leader.cpp
             devices/test_webxr.cpp)
target_link_libraries(test_devices PRIVATE tether_device_evdev tether_session tether_viewer tether_leader tether_device_webxr)
# A WebXR headset emulated in a real browser (issue 24): Chromium and IWER from npm, installed
# into build/webxr-test by deploy/setup-browser-tests.sh (or TETHER_WEBXR_NODE_MODULES); alone, because its revoke deadlines are
# live (about 30 s).
add_executable(test_webxr_browser devices/test_webxr_browser.cpp)
target_link_libraries(test_webxr_browser PRIVATE tether_common GTest::gtest_main)
target_compile_options(test_webxr_browser PRIVATE -include ${CMAKE_CURRENT_SOURCE_DIR}/support/paths.hpp)
add_dependencies(test_webxr_browser tether-device-webxr tether-supervisor tether-logger tether-follower-sim tether-authority
                 tether-mapper tether-servo tether-feedback tether-review)
gtest_discover_tests(test_webxr_browser DISCOVERY_TIMEOUT 30 PROPERTIES TIMEOUT 180 LABELS process RUN_SERIAL TRUE
                     ENVIRONMENT "TETHER_BUS_KEY=${TETHER_TEST_BUS_KEY}")
add_dependencies(test_devices tether-device-evdev)
# tether-viewer under Xvfb: playback of the replay fixture, and live driven by a synthetic script.
add_test(NAME viewer.xvfb_playback_and_live_drive
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/deploy/test_viewer.sh ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR} 7716)
set_tests_properties(viewer.xvfb_playback_and_live_drive PROPERTIES TIMEOUT 120 SKIP_RETURN_CODE 77 PASS_REGULAR_EXPRESSION "viewer: PASS")
# Issue 9: the dexterous hand, the human hand model, the retargeter and its node.
tether_gtest(test_retarget lockstep retarget/test_hand_model.cpp retarget/test_retargeter.cpp retarget/test_retarget_loop.cpp)
target_link_libraries(test_retarget PRIVATE tether_retarget tether_operator tether_device_sim_node tether_authority_node tether_logger tether_hand_report tether_hand_sim_node mujoco::mujoco)
add_test(NAME sim.hand_files_are_generated_and_current
         COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/sim/models/generate_hand.py --check)
add_test(NAME deploy.hand_retarget_processes
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/deploy/test_hand_deploy.sh ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR} 7717)
set_tests_properties(deploy.hand_retarget_processes PROPERTIES TIMEOUT 90 PASS_REGULAR_EXPRESSION "hand deploy: ok")

# The committed .clang-format, enforced.
add_test(NAME style.clang_format COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/style/check_format.sh ${PROJECT_SOURCE_DIR})
set_tests_properties(style.clang_format PROPERTIES TIMEOUT 120 PASS_REGULAR_EXPRESSION "follow .clang-format")

# The docs: every link inside the repository, every binary documented in its folder's README.
add_test(NAME docs.links_resolve_and_every_binary_is_documented COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/style/check_docs.py ${PROJECT_SOURCE_DIR})

# The config tables in the folder READMEs are what each binary's --print-config says.
add_test(NAME docs.config_tables_are_current COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/tools/docs/config_tables.py check ${PROJECT_BINARY_DIR})

# The benchmark tables in docs/performance.md are what the committed JSON says.
add_test(NAME docs.performance_tables_are_current COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/tools/bench/tables.py check)

# An installed tree runs with its sources and build tree hidden (cmake --install, then lockstep).
add_test(NAME deploy.installed_tree_runs_without_sources
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/deploy/test_install.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
set_tests_properties(deploy.installed_tree_runs_without_sources PROPERTIES TIMEOUT 180 RUN_SERIAL TRUE PASS_REGULAR_EXPRESSION "install: PASS")

# Every other test (scripts, tools) gets the suite's bus key too, and a label by what it runs:
# the shipped drills and robot imports in lockstep; *_live, *deploy* and deploy.* run real processes under the
# supervisor or scripts; the generator and schema checks are unit.
get_property(tether_script_tests DIRECTORY PROPERTY TESTS)
foreach(t IN LISTS tether_script_tests)
  set_property(TEST ${t} APPEND PROPERTY ENVIRONMENT "TETHER_BUS_KEY=${TETHER_TEST_BUS_KEY}")
  if(t MATCHES "_live|deploy|^viewer\\.|^e2e\\.")
    set_property(TEST ${t} PROPERTY LABELS deploy)
  elseif(t MATCHES "^fault\\.|^robot\\.")
    set_property(TEST ${t} PROPERTY LABELS lockstep)
  else()
    set_property(TEST ${t} PROPERTY LABELS unit)
  endif()
endforeach()

# Two hosts (issue 23): the link's model, the rig's namespaces, and the clock exchange across it.
tether_gtest(test_link unit tools/test_link_impairment.cpp)
target_link_libraries(test_link PRIVATE tether_link)
add_test(NAME deploy.two_host_clock
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/deploy/test_two_host_clock.sh ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR} 7731)
set_tests_properties(deploy.two_host_clock PROPERTIES TIMEOUT 90 SKIP_RETURN_CODE 77 PASS_REGULAR_EXPRESSION "two-host clock: PASS"
                     ENVIRONMENT "TETHER_BUS_KEY=${TETHER_TEST_BUS_KEY}")
# The two-host teleoperation session as one command, recorded and accepted by tether-audit.
add_test(NAME deploy.two_host_session
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/deploy/test_two_host_session.sh ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR} 7735)
set_tests_properties(deploy.two_host_session PROPERTIES TIMEOUT 150 RUN_SERIAL TRUE SKIP_RETURN_CODE 77
                     PASS_REGULAR_EXPRESSION "two-host session: PASS" ENVIRONMENT "TETHER_BUS_KEY=${TETHER_TEST_BUS_KEY}")
# The authority drill and the two-host scenarios live across the rig's two hosts (timing: alone).
add_test(NAME fault.two_host_drills_live
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/deploy/test_two_host_drill.sh ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR} 7733)
set_tests_properties(fault.two_host_drills_live PROPERTIES TIMEOUT 300 RUN_SERIAL TRUE SKIP_RETURN_CODE 77
                     PASS_REGULAR_EXPRESSION "two-host drill: PASS" ENVIRONMENT "TETHER_BUS_KEY=${TETHER_TEST_BUS_KEY}")

# tether-planner: the pure parts (unit) and planned motion through the whole loop (lockstep).
tether_gtest(test_planner unit planner/test_motion_planner.cpp)
target_link_libraries(test_planner PRIVATE tether_planner tether_follower)
tether_gtest(test_planned_motion lockstep planner/test_planned_motion.cpp)
target_link_libraries(test_planned_motion PRIVATE tether_session tether_planner_node)

find_package(Catch2 CONFIG REQUIRED)
include(Catch)

file(GLOB QMAP_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/core/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/server/*.cpp)
add_executable(qmap_tests main.cpp ${QMAP_TEST_SOURCES})
target_link_libraries(qmap_tests PRIVATE qmap_app Catch2::Catch2)
target_compile_definitions(qmap_tests PRIVATE
  QMAP_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data"
  QMAP_CLI_PATH="$<TARGET_FILE:qmap>"
  QMAP_PROTO_DIR="${PROJECT_SOURCE_DIR}/proto")
add_dependencies(qmap_tests qmap)
# Fast tests by default; tests tagged [slow] run with `ctest -L slow` or the
# QMAP_SLOW_TESTS=1 environment of tests/run.sh.
catch_discover_tests(qmap_tests TEST_SPEC "~[slow]" PROPERTIES LABELS fast)
catch_discover_tests(qmap_tests TEST_SPEC "[slow]" TEST_SUFFIX " (slow)" PROPERTIES LABELS slow)

add_executable(qmap_bench bench/qmap_bench.cpp)
target_link_libraries(qmap_bench PRIVATE qmap_app)
target_compile_definitions(qmap_bench PRIVATE QMAP_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data")

# The command line, end to end, with Debian's python3 (python3-jsonschema).
add_test(NAME cli COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_cli.py)
set_tests_properties(cli PROPERTIES LABELS fast ENVIRONMENT
  "QMAP_CLI=$<TARGET_FILE:qmap>;QMAP_TEST_DATA_DIR=${CMAKE_CURRENT_SOURCE_DIR}/data;QMAP_PROTO_DIR=${PROJECT_SOURCE_DIR}/proto")

# qmap-server end to end (real binary, ephemeral port): fast suite on small models; every
# model as OBJ, multipart and Draco under the slow label.
foreach(suite fast slow)
  add_test(NAME server_http_${suite}
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/server/test_http.py ${suite})
  set_tests_properties(server_http_${suite} PROPERTIES LABELS ${suite} ENVIRONMENT
    "QMAP_SERVER=$<TARGET_FILE:qmap-server>;QMAP_CLI=$<TARGET_FILE:qmap>;QMAP_TEST_DATA_DIR=${CMAKE_CURRENT_SOURCE_DIR}/data;QMAP_PROTO_DIR=${PROJECT_SOURCE_DIR}/proto")
endforeach()

include(${CMAKE_CURRENT_SOURCE_DIR}/../clients/tests.cmake OPTIONAL)
